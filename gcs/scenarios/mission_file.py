"""A target's route from a mission file: QGroundControl's ``.plan`` or a MAVLink waypoint file.

A user plans the swarm's route where they plan any flight (QGroundControl, Mission Planner,
MAVProxy ``wp save``) and a scenario names the file (``[target] kind = "mission"``). The
route is the mission's positional navigation items in order (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT
and the NAV_LOITER_* items; takeoff, land, return and DO_* items carry no point of the route),
moved into the fleet frame at the scenario's origin with :func:`protocol.frames.geodetic_to_enu`.

Altitudes as the mission frames define them: MAV_FRAME_GLOBAL(_INT) above mean sea level,
MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) above home. Home is the plan's ``plannedHomePosition``
(AMSL) in a ``.plan``, item 0 in a waypoint file (``QGC WPL 110``, read with pymavlink's
:class:`~pymavlink.mavwp.MAVWPLoader`), as ArduPilot, MAVProxy and QGroundControl write it.
Terrain-relative frames need terrain data the scenario does not have: refused.

Every problem raises :class:`MissionFileError` with one line naming the file and the item.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, geodetic_to_enu

if TYPE_CHECKING:
    from gcs.scenarios.scenario import FleetOrigin

ROUTE_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_SPLINE_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM,
                            M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LOITER_TO_ALT})
"""Mission commands whose position is a point of the route."""
AMSL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
MAX_DISTANCE_FROM_ORIGIN_M = 100_000.0
"""A route point farther than this from the scenario's origin is a mistake (an origin left at its default)."""
WPL_HEADER = "QGC WPL"


class MissionFileError(ValueError):
    """A mission file cannot be read or holds no usable route; the message is one line."""


@dataclass(frozen=True, kw_only=True)
class RoutePoint:
    """One point of the route as the file has it: WGS-84 degrees and altitude above mean sea level, m."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


def mission_route_m(path: Path, origin: FleetOrigin) -> np.ndarray:
    """The route (K, 3) of the mission file at ``path`` in the fleet frame at ``origin`` (ENU, m)."""
    geo = GeoPoint(lat_deg=origin.lat_deg, lon_deg=origin.lon_deg, alt_m=origin.alt_m)
    return route_enu_m(read_route(path), geo, source=str(path))


def read_route(path: Path) -> list[RoutePoint]:
    """The route of the mission file at ``path``: a ``.plan`` (JSON) or a waypoint file (``QGC WPL``)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{path}: cannot read mission file: {getattr(exc, 'strerror', None) or exc}") from None
    if text.lstrip().startswith(WPL_HEADER):
        points = _wpl_route(path)
    else:
        points = _plan_route(path, text)
    if not points:
        raise MissionFileError(f"{path}: the mission has no waypoint with a position "
                               f"(commands {', '.join(map(str, sorted(ROUTE_COMMANDS)))})")
    return points


def route_enu_m(points: list[RoutePoint], origin: GeoPoint, *, source: str) -> np.ndarray:
    """The route (K, 3) in the fleet frame at ``origin`` (ENU, m), consecutive repeats dropped."""
    enu = geodetic_to_enu([p.lat_deg for p in points], [p.lon_deg for p in points],
                          [p.alt_amsl_m for p in points], origin)
    farthest = int(np.argmax(np.linalg.norm(enu[:, :2], axis=1)))
    distance = float(np.linalg.norm(enu[farthest, :2]))
    if distance > MAX_DISTANCE_FROM_ORIGIN_M:
        raise MissionFileError(f"{source}: waypoint {farthest + 1} of the route is {distance / 1000:.0f} km from the "
                               f"scenario's origin ({origin.lat_deg:g}, {origin.lon_deg:g}); set [origin] to the "
                               "mission's area")
    keep = np.concatenate(([True], np.linalg.norm(np.diff(enu, axis=0), axis=1) > 1e-6))
    return enu[keep]


def _altitude_amsl_m(frame: int, alt_m: float, home_amsl_m: float | None, *, where: str) -> float:
    if frame in AMSL_FRAMES:
        return alt_m
    if frame in RELATIVE_FRAMES:
        if home_amsl_m is None:
            raise MissionFileError(f"{where}: altitude relative to home, but the file has no home position")
        return home_amsl_m + alt_m
    raise MissionFileError(f"{where}: frame {frame} is not supported (use a global frame, AMSL or relative "
                           "to home; terrain-relative altitudes need terrain data)")


def _point(lat: float, lon: float, alt_m: float, frame: int, home_amsl_m: float | None, *, where: str) -> RoutePoint:
    if not all(math.isfinite(v) for v in (lat, lon, alt_m)):
        raise MissionFileError(f"{where}: position ({lat}, {lon}, {alt_m}) is not finite")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise MissionFileError(f"{where}: latitude {lat:g} or longitude {lon:g} is out of range")
    return RoutePoint(lat_deg=lat, lon_deg=lon, alt_amsl_m=_altitude_amsl_m(frame, alt_m, home_amsl_m, where=where))


def _wpl_route(path: Path) -> list[RoutePoint]:
    # pymavlink's loader is imported here: it pulls in mavutil, which a scenario without a mission never needs.
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    try:
        loader.load(str(path))
    except Exception as exc:  # mavwp raises bare Exception or ValueError on a malformed line
        raise MissionFileError(f"{path}: not a MAVLink waypoint file: {' '.join(str(exc).split())}") from None
    items = [loader.wp(k) for k in range(loader.count())]
    if not items:
        raise MissionFileError(f"{path}: the waypoint file has no items")
    home = items[0]  # item 0 is home, as ArduPilot, MAVProxy and QGroundControl write the file
    home_amsl_m = float(home.z) if home.frame in AMSL_FRAMES else None
    return [_point(float(item.x), float(item.y), float(item.z), item.frame, home_amsl_m,
                   where=f"{path}: item {item.seq}")
            for item in items[1:] if item.command in ROUTE_COMMANDS]


def _plan_route(path: Path, text: str) -> list[RoutePoint]:
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: neither a QGroundControl .plan (invalid JSON: {exc.msg} at line "
                               f"{exc.lineno}) nor a waypoint file ({WPL_HEADER} 110)") from None
    mission = plan.get("mission") if isinstance(plan, dict) else None
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError(f"{path}: not a QGroundControl .plan: no mission.items list")
    home = mission.get("plannedHomePosition")
    home_amsl_m = None
    if isinstance(home, list) and len(home) == 3 and all(_is_number(v) for v in home):
        home_amsl_m = float(home[2])
    points = []
    for k, item in enumerate(mission["items"]):
        where = f"{path}: mission item {k + 1}"
        if not isinstance(item, dict):
            raise MissionFileError(f"{where}: must be a JSON object")
        if item.get("type") != "SimpleItem":
            raise MissionFileError(f"{where}: {item.get('complexItemType', item.get('type'))!s} items are not "
                                   "supported (only simple waypoints)")
        command, frame, params = item.get("command"), item.get("frame"), item.get("params")
        if not (isinstance(command, int) and isinstance(frame, int) and isinstance(params, list)
                and len(params) == 7):
            raise MissionFileError(f"{where}: needs integer command and frame and 7 params")
        if command not in ROUTE_COMMANDS:
            continue
        lat, lon, alt = params[4:7]
        if not all(_is_number(v) for v in (lat, lon, alt)):
            raise MissionFileError(f"{where}: latitude, longitude and altitude must be numbers, got {params[4:7]}")
        points.append(_point(float(lat), float(lon), float(alt), frame, home_amsl_m, where=where))
    return points


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
