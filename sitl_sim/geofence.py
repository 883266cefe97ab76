"""The geofence a ground station uploads with the mission protocol: its geometry and its breach test.

Pure geometry on the fleet frame's east-north plane (m): inclusion and exclusion polygons
(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*, param1 the vertex count) and circles
(MAV_CMD_NAV_FENCE_CIRCLE_*, param1 the radius), and the fence return point. The families
read inclusion zones differently: PX4's ``Geofence::checkPolygons`` wants the vehicle inside
*any* inclusion zone (their union), ArduPilot's ``AC_PolyFence_loader::breached`` inside *every*
one (their intersection); both want it outside every exclusion zone.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from protocol.dialect import mavlink as M
from sitl_sim.mission_runner import ItemPosition
from sitl_sim.mission_server import MissionItem


@dataclass(frozen=True)
class Polygon:
    """A fence polygon: its vertices (k, 2) east-north in the fleet frame, m."""

    vertices_en_m: np.ndarray
    inclusion: bool

    def contains(self, point_en_m: np.ndarray) -> bool:
        """Whether the point lies inside (even-odd ray crossing, as both firmwares' Polygon_outside)."""
        x, y = float(point_en_m[0]), float(point_en_m[1])
        xs, ys = self.vertices_en_m[:, 0], self.vertices_en_m[:, 1]
        xs_next, ys_next = np.roll(xs, -1), np.roll(ys, -1)
        straddles = (ys > y) != (ys_next > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            crossing_x = xs + (y - ys) * (xs_next - xs) / (ys_next - ys)
        return bool(np.count_nonzero(straddles & (x < crossing_x)) % 2)


@dataclass(frozen=True)
class Circle:
    """A fence circle: its centre east-north in the fleet frame and its radius, m."""

    center_en_m: np.ndarray
    radius_m: float
    inclusion: bool

    def contains(self, point_en_m: np.ndarray) -> bool:
        return math.hypot(point_en_m[0] - self.center_en_m[0], point_en_m[1] - self.center_en_m[1]) <= self.radius_m


Zone = Polygon | Circle


class FenceError(ValueError):
    """Fence items that do not make a fence (a polygon cut short, a circle without a radius)."""


@dataclass(frozen=True)
class Fence:
    """The uploaded fence: its zones and its return point (fleet ENU, m; None: none uploaded)."""

    zones: tuple[Zone, ...]
    return_point_m: np.ndarray | None = None

    @property
    def empty(self) -> bool:
        return not self.zones

    def breach(self, point_en_m: np.ndarray, *, inclusion_union: bool) -> str | None:
        """Why ``point_en_m`` (east, north, m) is outside the fence, or None when it is inside.
        ``inclusion_union``: inside any inclusion zone will do (PX4); else inside every one (ArduPilot)."""
        inclusions = [zone for zone in self.zones if zone.inclusion]
        for zone in self.zones:
            if not zone.inclusion and zone.contains(point_en_m):
                return f"inside an exclusion {_kind(zone)}"
        if not inclusions:
            return None
        inside = [zone.contains(point_en_m) for zone in inclusions]
        if inclusion_union and not any(inside):
            return "outside every inclusion zone"
        if not inclusion_union and not all(inside):
            return f"outside an inclusion {_kind(inclusions[inside.index(False)])}"
        return None


def _kind(zone: Zone) -> str:
    return "polygon" if isinstance(zone, Polygon) else "circle"


_POLYGONS = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLES = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}


def fence_from_items(items: Sequence[MissionItem], position: ItemPosition) -> Fence:
    """The fence of a fence upload's items, their points placed by ``position`` (fleet ENU, m).
    Raises :class:`FenceError` for items that do not make one."""
    zones: list[Zone] = []
    return_point = None
    seq = 0
    while seq < len(items):
        item = items[seq]
        point = position(item)
        if item.command in _POLYGONS:
            count = round(item.params[0]) if math.isfinite(item.params[0]) else 0
            group = items[seq:seq + count]
            if count < 3 or len(group) < count or any(i.command != item.command for i in group):
                raise FenceError(f"fence item {seq}: a polygon of {count} vertices is incomplete")
            vertices = [position(i) for i in group]
            if any(v is None for v in vertices):
                raise FenceError(f"fence item {seq}: a polygon vertex at 0, 0")
            zones.append(Polygon(np.array([v[:2] for v in vertices]), _POLYGONS[item.command]))
            seq += count
            continue
        if item.command in _CIRCLES:
            radius = item.params[0]
            if point is None or not (math.isfinite(radius) and radius > 0):
                raise FenceError(f"fence item {seq}: a circle needs a centre and a radius above 0")
            zones.append(Circle(point[:2].copy(), float(radius), _CIRCLES[item.command]))
        elif item.command == M.MAV_CMD_NAV_FENCE_RETURN_POINT:
            return_point = point
        seq += 1
    return Fence(tuple(zones), return_point)


def braking_point_en_m(pos_en_m: np.ndarray, vel_en_mps: np.ndarray, accel_mps2: float) -> np.ndarray:
    """Where the vehicle would stop braking at ``accel_mps2`` from ``vel_en_mps`` (PX4's GF_PREDICT), m."""
    speed = math.hypot(vel_en_mps[0], vel_en_mps[1])
    if speed < 1e-6 or accel_mps2 <= 0:
        return pos_en_m[:2].copy()
    return pos_en_m[:2] + vel_en_mps[:2] * (speed / (2.0 * accel_mps2))
