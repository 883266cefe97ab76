"""Scenarios: TOML files naming the fleet, the field constants, the target and the obstacles.

The paper's cases ship as package data in :mod:`gcs.scenarios`; any other ``.toml`` file
can be loaded by path. A scenario's name is its file name without ``.toml``.

Schema (positions in the fleet frame: x east, y north, z up, metres from ``origin``)::

    description = "one line"                  # required
    duration_s = 1000.0                       # required, > 0
    z_d_m = 10.0                              # required, flight altitude z_d
    planar = true                             # required, fly in the plane z = z_d
    leader = 0                                # required, index into initial_positions_m
    initial_positions_m = [[30, 40], [20, 80, 0]]  # required; [x, y] means z = 0 (on the ground)
    safety_distance_m = 10.0                  # optional (default 10), closest pair allowed
    min_obstacle_clearance_m = 15.0           # optional (default 15)

    [origin]                                  # optional, geodetic fleet origin
    lat_deg = 53.567
    lon_deg = 10.106
    alt_m = 10.0                              # AMSL

    [field]                                   # optional; any FieldParams attribute, Table I if absent
    far_field = "continuous"                  # "printed" | "continuous" | "linear"

    [target]                                  # required
    kind = "constant-velocity"                # "static" | "constant-velocity" | "waypoints"
    pos_m = [200.0, 300.0, 10.0]              # static and constant-velocity: position at t = 0
    vel_mps = [0.3, -0.2, 0.0]                # constant-velocity
    # waypoints: points_m = [[x, y, z], ...] and speed_mps = 1.0
    # mission: file = "route.plan" (a QGC .plan or WPL 110 file, relative to the scenario) and speed_mps

    [[obstacles]]                             # optional, any number
    pos_m = [100.0, 100.0, 10.0]
    vel_mps = [0.0, 0.0, 0.0]                 # optional, static if absent

    # A target that reports itself over MAVLink ([target] kind = "live" with a [target.script]),
    # [[traffic]] that does, and [environment]: see gcs.scenarios.live.

Time t = 0 of the target and obstacle models is the start of the formation. Every problem
with a file raises :class:`ScenarioError` with a one-line message naming the file and field.
"""
from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gcs.formation.potential import DEFAULT_FIELD, FieldParams, InvalidFieldParams
from gcs.formation.targets import ConstantVelocityTarget, Obstacles, StaticTarget, TargetModel, WaypointTarget
from gcs.scenarios.live import (Environment, LiveTarget, Traffic, check_idents, parse_environment, parse_live_target,
                                parse_traffic)
from gcs.scenarios.mission_file import MissionFileError, mission_route_m

DEFAULT_SAFETY_DISTANCE_M = 10.0
DEFAULT_MIN_OBSTACLE_CLEARANCE_M = 15.0
# A field near Hamburg (the authors' university), ground 10 m above sea level.
DEFAULT_ORIGIN_LAT_DEG = 53.567
DEFAULT_ORIGIN_LON_DEG = 10.106
DEFAULT_ORIGIN_ALT_M = 10.0
SCENARIO_PACKAGE = "gcs.scenarios"
TARGET_KINDS = ("static", "constant-velocity", "waypoints", "mission", "live")

_REQUIRED = object()


class ScenarioError(ValueError):
    """A scenario cannot be found or its file is invalid; the message is one line."""


@dataclass(frozen=True, kw_only=True)
class FleetOrigin:
    """Geodetic origin of the fleet frame: latitude and longitude (deg), altitude AMSL (m)."""

    lat_deg: float = DEFAULT_ORIGIN_LAT_DEG
    lon_deg: float = DEFAULT_ORIGIN_LON_DEG
    alt_m: float = DEFAULT_ORIGIN_ALT_M


@dataclass(frozen=True, kw_only=True, eq=False)
class Scenario:
    """One formation flight.

    Attributes:
        name: file name without ``.toml``.
        description: one line.
        duration_s: flight time from the formation start, s.
        z_d_m: flight altitude z_d, m.
        planar: the formation flies in the plane z = z_d (forces projected onto xy).
        safety_distance_m: closest distance allowed between two vehicles, m.
        min_obstacle_clearance_m: closest distance allowed to an obstacle, m.
        origin: geodetic origin of the fleet frame.
        field: the potential-field constants, including the eq. (23) reading.
        leader: index of the leader in ``initial_positions_m``.
        initial_positions_m: where the vehicles start (N, 3), fleet frame, m.
        target: the target's motion (for a live target, its script).
        obstacles: the obstacles' motion.
        source: the file it was read from.
        live_target: set when ``gcs run`` takes the target from MAVLink (:mod:`gcs.scenarios.live`).
        traffic: moving obstacles that report themselves over MAVLink.
        environment: how the ground station treats tracks.
    """

    name: str
    description: str
    duration_s: float
    z_d_m: float
    planar: bool
    safety_distance_m: float
    min_obstacle_clearance_m: float
    origin: FleetOrigin
    field: FieldParams
    leader: int
    initial_positions_m: np.ndarray
    target: TargetModel
    obstacles: Obstacles
    source: str
    live_target: LiveTarget | None = None
    traffic: tuple[Traffic, ...] = ()
    environment: Environment

    @property
    def vehicle_count(self) -> int:
        return self.initial_positions_m.shape[0]


class _Table:
    """Typed access to one TOML table, with errors naming ``file: field 'a.b'``."""

    def __init__(self, data: dict[str, Any], *, source: str, prefix: str = "") -> None:
        self.data = data
        self.source = source
        self.prefix = prefix
        self.used: set[str] = set()

    def error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: field '{self.prefix}{key}' {message}")

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _REQUIRED:
            raise self.error(key, "is required but missing")
        return default

    def number(self, key: str, default: Any = _REQUIRED) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"must be a number, got {value!r}")
        return float(value)

    def integer(self, key: str, default: Any = _REQUIRED) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        return value

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {value!r}")
        return value

    def string(self, key: str, default: Any = _REQUIRED) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        return value

    def vector(self, key: str, default: Any = _REQUIRED, *, sizes: tuple[int, ...] = (3,)) -> np.ndarray:
        value = self._get(key, default)
        if not _is_vector(value, sizes):
            raise self.error(key, f"must be a list of {' or '.join(map(str, sizes))} numbers, got {value!r}")
        return np.array(value, dtype=float)

    def vectors(self, key: str, *, sizes: tuple[int, ...] = (3,)) -> list[np.ndarray]:
        value = self._get(key, _REQUIRED)
        if not isinstance(value, list) or not value:
            raise self.error(key, f"must be a non-empty list of points, got {value!r}")
        for k, item in enumerate(value):
            if not _is_vector(item, sizes):
                raise self.error(f"{key}[{k}]", f"must be a list of {' or '.join(map(str, sizes))} numbers, "
                                 f"got {item!r}")
        return [np.array(item, dtype=float) for item in value]

    def table(self, key: str, *, required: bool = False) -> _Table:
        value = self._get(key, _REQUIRED if required else {})
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {value!r}")
        return _Table(value, source=self.source, prefix=f"{self.prefix}{key}.")

    def tables(self, key: str) -> list[_Table]:
        value = self._get(key, [])
        if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
            raise self.error(key, f"must be an array of tables ([[{self.prefix}{key}]]), got {value!r}")
        return [_Table(item, source=self.source, prefix=f"{self.prefix}{key}[{k}].")
                for k, item in enumerate(value)]

    def finish(self) -> None:
        """Reject keys nobody asked for."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            raise self.error(unknown[0], f"is not a known setting (known here: {known})")


def _is_vector(value: Any, sizes: tuple[int, ...]) -> bool:
    return (isinstance(value, list) and len(value) in sizes
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                    for x in value))


def _parse_field(table: _Table) -> FieldParams:
    values: dict[str, Any] = {}
    for f in fields(FieldParams):
        default = getattr(DEFAULT_FIELD, f.name)
        if f.name == "far_field":
            values[f.name] = table.string(f.name, default)
        else:
            values[f.name] = table.number(f.name, default)
    table.finish()
    try:
        return FieldParams(**values)
    except InvalidFieldParams as exc:
        raise table.error(exc.field, exc.reason) from None


def _parse_target(table: _Table, parse_motion: Callable[[_Table], TargetModel]) -> tuple[TargetModel, LiveTarget | None]:
    """The ``[target]`` table: its motion, and for kind "live" how it reports itself."""
    if table.string("kind") == "live":
        live = parse_live_target(table)
        script = parse_motion(table.table("script", required=True))
        table.finish()
        return script, live
    return parse_motion(table), None


def _parse_motion(table: _Table, origin: FleetOrigin, directory: Path) -> TargetModel:
    kind = table.string("kind")
    if kind == "static":
        target: TargetModel = StaticTarget(pos_m=table.vector("pos_m"))
    elif kind == "constant-velocity":
        target = ConstantVelocityTarget(pos0_m=table.vector("pos_m"), vel_mps=table.vector("vel_mps"))
    elif kind == "waypoints":
        points = table.vectors("points_m")
        speed = table.number("speed_mps")
        try:
            target = WaypointTarget(points_m=np.array(points), speed_mps=speed)
        except ValueError as exc:
            raise table.error("points_m", f"is invalid: {exc}") from None
    elif kind == "mission":
        try:
            target = WaypointTarget(points_m=mission_route_m(directory / table.string("file"), origin),
                                    speed_mps=table.number("speed_mps"))
        except (MissionFileError, ValueError) as exc:
            raise table.error("file", f"gives no route: {exc}") from None
    else:
        allowed = TARGET_KINDS if table.prefix == "target." else TARGET_KINDS[:-1]
        raise table.error("kind", f"must be one of {', '.join(allowed)}, got {kind!r}")
    table.finish()
    return target


def _parse_obstacles(tables: list[_Table]) -> Obstacles:
    pos, vel = [], []
    for table in tables:
        pos.append(table.vector("pos_m"))
        vel.append(table.vector("vel_mps", [0.0, 0.0, 0.0]))
        table.finish()
    if not pos:
        return Obstacles.none()
    return Obstacles(pos0_m=np.array(pos), vel_mps=np.array(vel))


def _parse_origin(table: _Table) -> FleetOrigin:
    lat = table.number("lat_deg", DEFAULT_ORIGIN_LAT_DEG)
    lon = table.number("lon_deg", DEFAULT_ORIGIN_LON_DEG)
    alt = table.number("alt_m", DEFAULT_ORIGIN_ALT_M)
    table.finish()
    if not -90.0 <= lat <= 90.0:
        raise table.error("lat_deg", f"must be within [-90, 90], got {lat!r}")
    if not -180.0 <= lon <= 180.0:
        raise table.error("lon_deg", f"must be within [-180, 180], got {lon!r}")
    return FleetOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt)


def _positive(table: _Table, key: str, value: float, *, allow_zero: bool = False) -> float:
    if value < 0 or (value == 0 and not allow_zero):
        raise table.error(key, f"must be {'non-negative' if allow_zero else 'positive'}, got {value!r}")
    return value


def parse_scenario(data: dict[str, Any], *, name: str, source: str, directory: Path | None = None) -> Scenario:
    """Build a :class:`Scenario` from parsed TOML ``data``; ``source`` names it in errors, ``directory``
    (default: the current one) is where the files it names are."""
    top = _Table(data, source=source)
    description = top.string("description")
    duration = _positive(top, "duration_s", top.number("duration_s"))
    z_d = top.number("z_d_m")
    planar = top.boolean("planar")
    safety = _positive(top, "safety_distance_m", top.number("safety_distance_m", DEFAULT_SAFETY_DISTANCE_M),
                       allow_zero=True)
    clearance = _positive(top, "min_obstacle_clearance_m",
                          top.number("min_obstacle_clearance_m", DEFAULT_MIN_OBSTACLE_CLEARANCE_M),
                          allow_zero=True)
    points = top.vectors("initial_positions_m", sizes=(2, 3))
    initial = np.array([np.append(p, 0.0) if p.size == 2 else p for p in points])
    initial.setflags(write=False)
    leader = top.integer("leader")
    if not 0 <= leader < initial.shape[0]:
        raise top.error("leader", f"must index initial_positions_m (0..{initial.shape[0] - 1}), got {leader}")
    origin = _parse_origin(top.table("origin"))
    field = _parse_field(top.table("field"))
    def parse_motion(table: _Table) -> TargetModel:
        return _parse_motion(table, origin, directory or Path.cwd())

    target, live_target = _parse_target(top.table("target", required=True), parse_motion)
    obstacles = _parse_obstacles(top.tables("obstacles"))
    traffic = tuple(parse_traffic(table, parse_motion) for table in top.tables("traffic"))
    check_idents(traffic, live_target, top.error)
    environment = parse_environment(top.table("environment"), default_vehicle_radius_m=field.r_beta_m)
    top.finish()
    return Scenario(name=name, description=description, duration_s=duration, z_d_m=z_d, planar=planar,
                    safety_distance_m=safety, min_obstacle_clearance_m=clearance, origin=origin,
                    field=field, leader=leader, initial_positions_m=initial, target=target,
                    obstacles=obstacles, source=source, live_target=live_target, traffic=traffic,
                    environment=environment)


def _parse_text(text: str, *, name: str, source: str, directory: Path) -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {' '.join(str(exc).split())}") from None
    return parse_scenario(data, name=name, source=source, directory=directory)


def _packaged() -> dict[str, Any]:
    """Packaged scenario files by name."""
    return {entry.name.removesuffix(".toml"): entry
            for entry in resources.files(SCENARIO_PACKAGE).iterdir()
            if entry.name.endswith(".toml") and entry.is_file()}


def _looks_like_path(name_or_path: str | os.PathLike[str]) -> bool:
    if isinstance(name_or_path, os.PathLike):
        return True
    return name_or_path.endswith(".toml") or os.sep in name_or_path or "/" in name_or_path


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """A packaged scenario by name (``paper-three``) or any scenario file by path.

    Raises:
        ScenarioError: unknown name, unreadable file, or invalid contents (one line).
    """
    if _looks_like_path(name_or_path):
        path = Path(name_or_path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read scenario file: {exc.strerror or exc}") from None
        return _parse_text(text, name=path.stem, source=str(path), directory=path.parent)
    packaged = _packaged()
    entry = packaged.get(str(name_or_path))
    if entry is None:
        raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; packaged scenarios: "
                            f"{', '.join(sorted(packaged))} (or give the path of a .toml file)")
    return _parse_text(entry.read_text(encoding="utf-8"), name=str(name_or_path), source=entry.name,
                       directory=Path(__file__).parent)  # package data sits beside this module


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every packaged scenario, sorted by name."""
    return [(name, load_scenario(name).description) for name in sorted(_packaged())]
