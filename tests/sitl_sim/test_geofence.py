"""The uploaded geofence's geometry: polygons, circles, inclusion and exclusion as each family reads them."""
from __future__ import annotations

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from sitl_sim.geofence import Circle, Fence, FenceError, Polygon, braking_point_en_m, fence_from_items
from sitl_sim.mission_server import MissionItem

SQUARE = Polygon(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]), inclusion=True)
# An L shape: the square's upper right quarter cut away (a concave polygon).
ELL = Polygon(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [5.0, 5.0], [5.0, 10.0], [0.0, 10.0]]), inclusion=True)


@pytest.mark.parametrize("point, inside", [((5.0, 5.0), True), ((-0.1, 5.0), False), ((9.9, 9.9), True),
                                           ((5.0, 10.1), False), ((15.0, 5.0), False)])
def test_polygon_contains(point, inside):
    assert SQUARE.contains(np.array(point)) is inside


def test_concave_polygon_excludes_its_notch():
    assert ELL.contains(np.array([2.0, 8.0])) and ELL.contains(np.array([8.0, 2.0]))
    assert not ELL.contains(np.array([8.0, 8.0]))


def test_inclusion_zones_are_a_union_on_px4_and_an_intersection_on_ardupilot():
    fence = Fence((SQUARE, Circle(np.array([20.0, 5.0]), 6.0, inclusion=True)))
    only_in_circle = np.array([22.0, 5.0])
    assert fence.breach(only_in_circle, inclusion_union=True) is None
    assert fence.breach(only_in_circle, inclusion_union=False) == "outside an inclusion polygon"
    assert fence.breach(np.array([50.0, 50.0]), inclusion_union=True) == "outside every inclusion zone"


def test_an_exclusion_zone_breaches_inside_whatever_the_inclusions():
    fence = Fence((SQUARE, Circle(np.array([5.0, 5.0]), 2.0, inclusion=False)))
    assert fence.breach(np.array([5.0, 6.0]), inclusion_union=True) == "inside an exclusion circle"
    assert fence.breach(np.array([1.0, 1.0]), inclusion_union=False) is None
    assert Fence((Circle(np.array([0.0, 0.0]), 2.0, inclusion=False),)).breach(np.array([9.0, 0.0]),
                                                                              inclusion_union=False) is None


def _vertex(count: float, east: float, north: float, command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION):
    return MissionItem(frame=M.MAV_FRAME_GLOBAL_INT, command=command, autocontinue=0, params=(count, 0.0, 0.0, 0.0),
                       x=int(east), y=int(north), z=0.0)


def _position(item: MissionItem) -> np.ndarray | None:
    return None if item.x == 0 and item.y == 0 else np.array([float(item.x), float(item.y), 0.0])


def test_fence_from_items_groups_polygon_vertices_and_reads_circles_and_the_return_point():
    items = [_vertex(3, 1, 1), _vertex(3, 10, 1), _vertex(3, 1, 10),
             _vertex(7.0, 5, 5, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION),
             _vertex(0, 2, 2, M.MAV_CMD_NAV_FENCE_RETURN_POINT)]
    fence = fence_from_items(items, _position)
    polygon, circle = fence.zones
    assert isinstance(polygon, Polygon) and polygon.inclusion and polygon.vertices_en_m.shape == (3, 2)
    assert isinstance(circle, Circle) and not circle.inclusion and circle.radius_m == 7.0
    assert fence.return_point_m.tolist() == [2.0, 2.0, 0.0]


@pytest.mark.parametrize("items, words", [
    ([_vertex(4, 1, 1), _vertex(4, 2, 1), _vertex(4, 2, 2)], "polygon of 4 vertices is incomplete"),
    ([_vertex(0.0, 5, 5, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)], "a circle needs a centre and a radius"),
])
def test_items_that_make_no_fence_are_one_line(items, words):
    with pytest.raises(FenceError, match=words):
        fence_from_items(items, _position)


def test_braking_point_is_v_squared_over_2a_ahead():
    point = braking_point_en_m(np.array([0.0, 0.0, 10.0]), np.array([6.0, 0.0, 0.0]), 3.0)
    assert point.tolist() == pytest.approx([6.0, 0.0])
