"""The live world of a scenario: a target and traffic that report themselves over MAVLink.

A scenario's target may be *live*: ``gcs run`` takes it from FOLLOW_TARGET or a system's
GLOBAL_POSITION_INT instead of the file, and the file's ``[target.script]`` says how the
scripted sender (``sitl-fleet``, ``python -m sitl_sim.live_target``) moves it and what
``gcs simulate`` flies offline. ``[[traffic]]`` entries are moving obstacles that nobody
tells the ground station about in advance: manned aircraft heard as ADSB_VEHICLE and
MAVLink vehicles outside the formation heard as GLOBAL_POSITION_INT. Schema::

    [target]
    kind = "live"
    source = "follow-target"          # or "global-position"
    system_id = 200                   # the sender; optional for follow-target (the first heard)
    rate_hz = 5.0                     # optional, how often the scripted sender reports
    silences_s = [[120.0, 150.0]]     # optional, [start, end) windows it is silent, s
    lost_after_s = 3.0                # optional, no report this long: target lost
    max_speed_mps = 40.0              # optional, a report implying a faster jump is dropped
    [target.script]                   # a static / constant-velocity / waypoints target table
    kind = "waypoints"
    points_m = [[0, 0, 10], [100, 0, 10]]
    speed_mps = 2.0

    [[traffic]]
    source = "adsb"                   # or "global-position"
    ident = 0xA1B2C3                  # ICAO address (adsb) or system id (global-position)
    callsign = "N123AB"               # optional
    rate_hz = 2.0                     # optional (defaults: adsb 2, global-position 5)
    silences_s = []                   # optional
    radius_m = 150.0                  # optional, its influence radius (default by source)
    [traffic.script]
    kind = "constant-velocity"
    pos_m = [-300, 100, 10]
    vel_mps = [8, 0, 0]

    [environment]                     # optional
    traffic_radius_m = 150.0          # ADSB traffic
    vehicle_radius_m = 30.0           # other MAVLink vehicles (default: the field's r^beta)
    track_timeout_s = 10.0            # a silent track is extrapolated this long, then dropped
    max_track_speed_mps = 150.0       # an obstacle report implying a faster jump is dropped
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gcs.formation.targets import TargetModel
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION

if TYPE_CHECKING:
    from gcs.scenarios.scenario import _Table

TARGET_SOURCES = (SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION)
TRAFFIC_SOURCES = (SOURCE_ADSB, SOURCE_GLOBAL_POSITION)

DEFAULT_TARGET_RATE_HZ = 5.0
"""FOLLOW_TARGET from QGroundControl or a phone comes at about this rate (MAVSDK's example sends 1-2 Hz)."""
DEFAULT_LOST_AFTER_S = 3.0
DEFAULT_TARGET_MAX_SPEED_MPS = 40.0
"""A person, a car or a small aircraft: a jump implying more is a bad fix, not motion."""
DEFAULT_TRAFFIC_RATE_HZ = {SOURCE_ADSB: 2.0, SOURCE_GLOBAL_POSITION: 5.0}
"""ADS-B Out broadcasts position twice a second (DO-260B); a MAVLink vehicle's stream rate is its own."""
DEFAULT_TRAFFIC_RADIUS_M = 150.0
"""About 500 ft: the separation 14 CFR 91.119(c) asks of aircraft from people and structures,
and at the 5-10 m/s of a slow intruder 15-30 s of warning; the paper's 30 m is for static
obstacles a vehicle can stop short of."""
DEFAULT_TRACK_TIMEOUT_S = 10.0
DEFAULT_MAX_TRACK_SPEED_MPS = 150.0
"""A light aircraft's cruise is 50-70 m/s; 150 m/s leaves room for airliners below 10 000 ft (250 kt)."""
MAX_ICAO_ADDRESS = 2**24 - 1


@dataclass(frozen=True, kw_only=True)
class LiveTarget:
    """A target that reports itself over MAVLink (``[target] kind = "live"``).

    Attributes:
        source: SOURCE_FOLLOW_TARGET or SOURCE_GLOBAL_POSITION.
        system_id: the sender to follow; None: the first FOLLOW_TARGET sender heard.
        rate_hz: how often the scripted sender reports, Hz.
        silences_s: [start, end) sim-time windows in which the scripted sender is silent, s.
        lost_after_s: no report for this long: the target is lost, s.
        max_speed_mps: a report implying a faster jump from the track is dropped, m/s.
    """

    source: str
    system_id: int | None
    rate_hz: float = DEFAULT_TARGET_RATE_HZ
    silences_s: tuple[tuple[float, float], ...] = ()
    lost_after_s: float = DEFAULT_LOST_AFTER_S
    max_speed_mps: float = DEFAULT_TARGET_MAX_SPEED_MPS


@dataclass(frozen=True, kw_only=True, eq=False)
class Traffic:
    """One moving obstacle that reports itself (``[[traffic]]``).

    Attributes:
        source: SOURCE_ADSB or SOURCE_GLOBAL_POSITION.
        ident: ICAO address (adsb) or system id (global-position).
        callsign: ADSB callsign ("" for none).
        script: its motion, fleet ENU, m (t = 0 at the formation start).
        rate_hz: how often it reports, Hz.
        silences_s: [start, end) sim-time windows in which it is silent, s.
        radius_m: its influence radius, m; None: the Environment's default for its source.
    """

    source: str
    ident: int
    callsign: str
    script: TargetModel
    rate_hz: float
    silences_s: tuple[tuple[float, float], ...] = ()
    radius_m: float | None = None


@dataclass(frozen=True, kw_only=True)
class Environment:
    """How the ground station treats tracks (``[environment]``).

    Attributes:
        traffic_radius_m: influence radius of ADSB traffic, m.
        vehicle_radius_m: influence radius of MAVLink vehicles outside the formation, m.
        track_timeout_s: a silent track is extrapolated this long, then dropped, s.
        max_track_speed_mps: an obstacle report implying a faster jump is dropped, m/s.
    """

    traffic_radius_m: float = DEFAULT_TRAFFIC_RADIUS_M
    vehicle_radius_m: float
    track_timeout_s: float = DEFAULT_TRACK_TIMEOUT_S
    max_track_speed_mps: float = DEFAULT_MAX_TRACK_SPEED_MPS

    def radius_m(self, traffic: Traffic) -> float:
        """The influence radius of ``traffic``: its own, or this environment's for its source."""
        if traffic.radius_m is not None:
            return traffic.radius_m
        return self.traffic_radius_m if traffic.source == SOURCE_ADSB else self.vehicle_radius_m


def _positive(table: _Table, key: str, default: float) -> float:
    value = table.number(key, default)
    if value <= 0:
        raise table.error(key, f"must be positive, got {value!r}")
    return value


def _source(table: _Table, allowed: tuple[str, ...]) -> str:
    source = table.string("source")
    if source not in allowed:
        raise table.error("source", f"must be one of {', '.join(allowed)}, got {source!r}")
    return source


def _system_id(table: _Table, key: str) -> int | None:
    """The system id in ``key`` (1..255), None when the table has none."""
    value = table.integer(key) if key in table.data else None
    if value is not None and not 1 <= value <= 255:
        raise table.error(key, f"must be a MAVLink system id (1..255), got {value!r}")
    return value


def _silences(table: _Table) -> tuple[tuple[float, float], ...]:
    windows = []
    raw = table._get("silences_s", [])
    if not isinstance(raw, list):
        raise table.error("silences_s", f"must be a list of [start, end] pairs, got {raw!r}")
    for k, window in enumerate(raw):
        if (not isinstance(window, list) or len(window) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in window)
                or not 0 <= window[0] < window[1]):
            raise table.error(f"silences_s[{k}]", f"must be [start, end] with 0 <= start < end, got {window!r}")
        windows.append((float(window[0]), float(window[1])))
    return tuple(windows)


def parse_live_target(table: _Table) -> LiveTarget:
    """The live part of a ``[target]`` table whose kind is "live" (its script is parsed by the caller)."""
    source = _source(table, TARGET_SOURCES)
    system_id = _system_id(table, "system_id")
    if source == SOURCE_GLOBAL_POSITION and system_id is None:
        raise table.error("system_id", "is required for source \"global-position\" (whose position to follow)")
    return LiveTarget(source=source, system_id=system_id,
                      rate_hz=_positive(table, "rate_hz", DEFAULT_TARGET_RATE_HZ), silences_s=_silences(table),
                      lost_after_s=_positive(table, "lost_after_s", DEFAULT_LOST_AFTER_S),
                      max_speed_mps=_positive(table, "max_speed_mps", DEFAULT_TARGET_MAX_SPEED_MPS))


def parse_traffic(table: _Table, parse_script: Callable[[_Table], TargetModel]) -> Traffic:
    """One ``[[traffic]]`` table; ``parse_script`` reads its ``[traffic.script]`` target table."""
    source = _source(table, TRAFFIC_SOURCES)
    ident = table.integer("ident")
    if source == SOURCE_ADSB and not 0 <= ident <= MAX_ICAO_ADDRESS:
        raise table.error("ident", f"must be a 24-bit ICAO address (0..{MAX_ICAO_ADDRESS:#x}), got {ident!r}")
    if source == SOURCE_GLOBAL_POSITION:
        _system_id(table, "ident")
    callsign = table.string("callsign", "")
    if len(callsign) > 8 or not callsign.isascii():
        raise table.error("callsign", f"must be at most 8 ASCII characters (ADSB_VEHICLE's field), got {callsign!r}")
    radius = table.number("radius_m", None) if "radius_m" in table.data else None
    table.used.add("radius_m")
    if radius is not None and radius <= 0:
        raise table.error("radius_m", f"must be positive, got {radius!r}")
    traffic = Traffic(source=source, ident=ident, callsign=callsign,
                      script=parse_script(table.table("script", required=True)),
                      rate_hz=_positive(table, "rate_hz", DEFAULT_TRAFFIC_RATE_HZ[source]),
                      silences_s=_silences(table), radius_m=radius)
    table.finish()
    return traffic


def parse_environment(table: _Table, *, default_vehicle_radius_m: float) -> Environment:
    """The ``[environment]`` table; other vehicles default to ``default_vehicle_radius_m`` (the field's r^beta)."""
    environment = Environment(
        traffic_radius_m=_positive(table, "traffic_radius_m", DEFAULT_TRAFFIC_RADIUS_M),
        vehicle_radius_m=_positive(table, "vehicle_radius_m", default_vehicle_radius_m),
        track_timeout_s=_positive(table, "track_timeout_s", DEFAULT_TRACK_TIMEOUT_S),
        max_track_speed_mps=_positive(table, "max_track_speed_mps", DEFAULT_MAX_TRACK_SPEED_MPS))
    table.finish()
    return environment


def check_idents(traffic: tuple[Traffic, ...], live_target: LiveTarget | None,
                 error: Callable[[str, str], Exception]) -> None:
    """Two tracks with one identity would be one track: refuse them (``error(field, message)``)."""
    seen: dict[tuple[str, int], str] = {}
    if live_target is not None and live_target.system_id is not None:
        seen[(SOURCE_GLOBAL_POSITION, live_target.system_id)] = "target.system_id"
    for k, item in enumerate(traffic):
        key = (item.source, item.ident)
        if key in seen:
            raise error(f"traffic[{k}].ident", f"repeats {seen[key]} ({item.source} {item.ident})")
        seen[key] = f"traffic[{k}].ident"
