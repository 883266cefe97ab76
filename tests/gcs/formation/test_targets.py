"""Target and obstacle motion models."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.formation.targets import ConstantVelocityTarget, Obstacles, StaticTarget, WaypointTarget


def test_static_target():
    target = StaticTarget(pos_m=[30.0, 20.0, 10.0])
    np.testing.assert_array_equal(target.position_m(0.0), [30, 20, 10])
    np.testing.assert_array_equal(target.position_m(500.0), [30, 20, 10])
    np.testing.assert_array_equal(target.velocity_mps(7.0), 0.0)
    target.position_m(0.0)[0] = 99.0  # callers get a copy
    assert target.position_m(0.0)[0] == 30.0


def test_constant_velocity_target_is_the_papers_line():
    target = ConstantVelocityTarget(pos0_m=[200.0, 300.0, 10.0], vel_mps=[0.3, -0.2, 0.0])
    np.testing.assert_allclose(target.position_m(100.0), [230.0, 280.0, 10.0])
    np.testing.assert_array_equal(target.velocity_mps(100.0), [0.3, -0.2, 0.0])
    with pytest.raises(ValueError):
        target.pos0_m[0] = 1.0  # read-only


def test_waypoints_at_constant_speed_hold_at_the_last():
    target = WaypointTarget(points_m=[[0, 0, 10], [30, 0, 10], [30, 40, 10]], speed_mps=2.0)
    assert target.path_length_m == 70.0
    np.testing.assert_allclose(target.position_m(0.0), [0, 0, 10])
    np.testing.assert_allclose(target.position_m(-5.0), [0, 0, 10])
    np.testing.assert_allclose(target.position_m(5.0), [10, 0, 10])
    np.testing.assert_allclose(target.velocity_mps(5.0), [2, 0, 0])
    np.testing.assert_allclose(target.position_m(15.0), [30, 0, 10])
    np.testing.assert_allclose(target.position_m(20.0), [30, 10, 10])
    np.testing.assert_allclose(target.velocity_mps(20.0), [0, 2, 0])
    np.testing.assert_allclose(target.position_m(35.0), [30, 40, 10])
    np.testing.assert_allclose(target.position_m(1e4), [30, 40, 10])
    np.testing.assert_array_equal(target.velocity_mps(35.0), 0.0)
    np.testing.assert_array_equal(target.velocity_mps(-1.0), 0.0)


def test_waypoint_velocity_matches_position_differences():
    target = WaypointTarget(points_m=[[0, 0, 0], [10, 10, 5], [-20, 10, 5]], speed_mps=1.5)
    corner_s = np.linalg.norm([10, 10, 5]) / 1.5
    end_s = target.path_length_m / 1.5
    for t in np.linspace(0.1, 40.0, 57):
        h = 1e-6
        numeric = (target.position_m(t + h) - target.position_m(t - h)) / (2 * h)
        if min(abs(t - corner_s), abs(t - end_s)) > 1e-3:
            np.testing.assert_allclose(target.velocity_mps(t), numeric, atol=1e-6)


@pytest.mark.parametrize("kwargs", [
    dict(points_m=[[0, 0, 0]], speed_mps=1.0),
    dict(points_m=[[0, 0, 0], [0, 0, 0]], speed_mps=1.0),
    dict(points_m=[[0, 0, 0], [1, 0, 0]], speed_mps=0.0),
    dict(points_m=[[0, 0], [1, 0]], speed_mps=1.0),
])
def test_waypoints_reject_bad_input(kwargs):
    with pytest.raises(ValueError):
        WaypointTarget(**kwargs)


def test_obstacles_static_and_moving():
    obstacles = Obstacles(pos0_m=[[100, 100, 10], [160, 160, 10]])
    assert obstacles.count == 2
    np.testing.assert_array_equal(obstacles.position_m(50.0), [[100, 100, 10], [160, 160, 10]])
    np.testing.assert_array_equal(obstacles.velocity_mps(50.0), np.zeros((2, 3)))
    moving = Obstacles(pos0_m=[[0, 0, 10], [5, 5, 10]], vel_mps=[[1, 0, 0], [0, -1, 0]])
    np.testing.assert_allclose(moving.position_m(2.0), [[2, 0, 10], [5, 3, 10]])
    np.testing.assert_array_equal(moving.velocity_mps(2.0), [[1, 0, 0], [0, -1, 0]])
    none = Obstacles.none()
    assert none.count == 0
    assert none.position_m(1.0).shape == (0, 3)
    assert none.velocity_mps(1.0).shape == (0, 3)
    with pytest.raises(ValueError, match="vel_mps"):
        Obstacles(pos0_m=[[0, 0, 0]], vel_mps=[[0, 0, 0], [1, 1, 1]])
    with pytest.raises(ValueError, match="pos0_m"):
        Obstacles(pos0_m=[0, 0, 0])
