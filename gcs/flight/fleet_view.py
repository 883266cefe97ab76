"""What a display shows of a flight: a frozen snapshot taken from the live (or replayed) state.

The flight (``gcs run``) or the replay (``gcs replay``) keeps a :class:`FlightStatus` up to
date: its phase, its vehicles and adapters, their link statistics, the metrics recorder and
the latest formation tick. A display calls :meth:`FleetObserver.snapshot` a few times a
second, on the event loop, and renders the :class:`FleetSnapshot` it gets: plain numbers and
strings, so rendering never touches the flight's objects.

Rates are measured between snapshots over ``RATE_WINDOW_S`` of the observer's clock (wall
time live, the recorded wall time in a replay): telemetry messages per second on each link,
the speed-up (vehicle seconds per wall second) and the setpoint rate (setpoints per vehicle
per second of vehicle time).
"""
from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gcs.environment.tracks import TrackView
from gcs.flight.adapters.base import AutopilotAdapter
from gcs.record.definitions import DEFAULT_STEADY_WINDOW_S
from gcs.record.metrics import MetricsRecorder
from gcs.flight.sampling import TickSample
from gcs.scenarios.scenario import Scenario
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink
from protocol.link_stats import LinkStats

RATE_WINDOW_S = 2.0
DEFAULT_ALTITUDE_TOLERANCE_M = 0.5
FORMATION_PHASE = "formation"
# system_status values that mean the vehicle is in trouble.
ALERT_STATES = frozenset({mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY,
                          mavlink.MAV_STATE_FLIGHT_TERMINATION})
Point = tuple[float, float, float]
"""x east, y north, z up in the fleet frame, m."""
LANDED_NAMES = {
    mavlink.MAV_LANDED_STATE_UNDEFINED: "?", mavlink.MAV_LANDED_STATE_ON_GROUND: "ground",
    mavlink.MAV_LANDED_STATE_IN_AIR: "air", mavlink.MAV_LANDED_STATE_TAKEOFF: "takeoff",
    mavlink.MAV_LANDED_STATE_LANDING: "landing",
}


@dataclass(eq=False)
class FlightStatus:
    """The live state of one flight, written by the flight (or replay), read by displays.

    Attributes:
        scenario: what is flown.
        phase: "connecting", "taking off", "formation", "landing", ... (free text).
        vehicles: the vehicles, in scenario order (empty until connected).
        adapters: their adapters, same order (empty until known).
        link_stats: the statistics of each vehicle's link, same order.
        recorder: the formation's metrics so far (None before the formation).
        tick: the latest formation tick (None before the formation).
        altitude_tolerance_m: a vehicle within this of z_d counts as arrived, m.
        lost: which vehicles are lost now (:mod:`gcs.flight.health`; None before the formation).
    """

    scenario: Scenario
    phase: str = "connecting"
    vehicles: Sequence[Vehicle] = ()
    adapters: Sequence[AutopilotAdapter] = ()
    link_stats: Sequence[LinkStats] = ()
    recorder: MetricsRecorder | None = None
    tick: TickSample | None = None
    altitude_tolerance_m: float = DEFAULT_ALTITUDE_TOLERANCE_M
    lost: Sequence[bool] | None = None


@dataclass(frozen=True, kw_only=True)
class VehicleRow:
    """One vehicle in a snapshot (positions in the fleet frame, m; None: not known yet).

    ``leader``: it leads now (after a failover, the new leader); ``lost``: unheard for the
    lost-vehicle timeout, out of the formation (:mod:`gcs.flight.health`). ``dropped``: frames
    from another address claiming the ids of a vehicle on its link (``LinkStats.foreign_drops``)
    plus its own telemetry no vehicle can send (``rejected_messages``).
    ``neighbours``: (label, distance m) of the vehicles within r^α; ``heartbeat_age_s`` in
    the observer's clock; ``mode_alert``: an emergency state, released to its pilot (a mode
    switch or failsafe), or not armed in the external mode while the formation flies.
    """

    index: int
    label: str
    system_id: int | None
    autopilot: str
    leader: bool
    lost: bool
    mode: str
    mode_alert: bool
    armed: bool
    landed: str
    active: bool | None
    pos_m: Point | None
    speed_mps: float | None
    altitude_error_m: float | None
    leader_distance_m: float | None
    neighbours: tuple[tuple[str, float], ...]
    heartbeat_age_s: float | None
    message_rate_hz: float | None
    loss_pct: float | None
    dropped: int | None
    battery_pct: int | None
    battery_v: float | None
    statustext: str
    statustext_severity: int | None


@dataclass(frozen=True, kw_only=True)
class FleetSnapshot:
    """The whole fleet at one instant, ready to render (see the module docstring)."""

    scenario: str
    phase: str
    vehicles: tuple[VehicleRow, ...]
    formation_time_s: float | None
    vehicle_time_s: float | None
    speedup: float | None
    target_m: Point | None
    obstacles_m: tuple[Point, ...]
    leader_target_m: float | None
    min_pair_m: float | None
    min_obstacle_m: float | None
    steady: bool | None
    setpoint_rate_hz: float | None
    z_d_m: float
    altitude_tolerance_m: float
    safety_distance_m: float
    obstacle_clearance_m: float
    tracks: tuple[TrackView, ...] = ()
    target_lost: bool = False


@dataclass
class _RateMeter:
    """Rate of a growing counter against a clock, over the last ``window_s``."""

    window_s: float
    samples: collections.deque[tuple[float, float]] = field(default_factory=collections.deque)

    def update(self, t_s: float, value: float) -> float | None:
        samples = self.samples
        samples.append((t_s, value))
        while len(samples) > 2 and t_s - samples[1][0] >= self.window_s:
            samples.popleft()
        t0, v0 = samples[0]
        return (value - v0) / (t_s - t0) if t_s > t0 else None


def _point(v: np.ndarray | None) -> Point | None:
    if v is None:
        return None
    x, y, z = v.tolist()
    return (x, y, z)


class FleetObserver:
    """Turns a :class:`FlightStatus` into :class:`FleetSnapshot` s, measuring rates between calls.

    Args:
        clock: the wall clock the rates are measured against, s.
        window_s: rate measurement window, s of that clock.
    """

    def __init__(self, *, clock: Callable[[], float] = time.monotonic, window_s: float = RATE_WINDOW_S) -> None:
        self.clock = clock
        self.window_s = window_s
        self._message_rates: dict[int, _RateMeter] = {}
        self._speedup = _RateMeter(window_s)
        self._setpoint_rate = _RateMeter(window_s)
        self._setpoint_meter_key: tuple[int, ...] = ()

    def snapshot(self, status: FlightStatus) -> FleetSnapshot:
        """The fleet as it is now."""
        now = self.clock()
        scenario = status.scenario
        vehicles = list(status.vehicles)
        positions = [_point(v.pos_m) for v in vehicles]  # plain tuples: math.dist beats numpy on 3 numbers
        leader = self._leader(status)
        leader_pos = positions[leader] if leader is not None else None
        rows = tuple(self._row(status, i, positions, leader_pos, now) for i in range(len(vehicles)))

        times = [v.time_s for v in vehicles if v.time_s is not None]
        vehicle_time = max(times) if times else None
        speedup = self._speedup.update(now, vehicle_time) if vehicle_time is not None else None
        setpoint_rate = self._measure_setpoint_rate(vehicles, vehicle_time)

        tick = status.tick
        t = tick.t_s if tick is not None else 0.0
        target = tick.target_m if tick is not None else scenario.target.position_m(t)
        obstacles = tick.obstacles_m if tick is not None else scenario.obstacles.position_m(t)
        recorder = status.recorder
        target_m = _point(target)
        leader_target = math.dist(leader_pos, target_m) if leader_pos is not None and target_m is not None else None
        return FleetSnapshot(
            scenario=scenario.name, phase=status.phase, vehicles=rows,
            formation_time_s=tick.t_s if tick is not None else None, vehicle_time_s=vehicle_time,
            speedup=speedup, target_m=target_m, obstacles_m=tuple(tuple(o) for o in obstacles.tolist()),
            leader_target_m=leader_target,
            min_pair_m=recorder.min_pair_distance_m if recorder is not None else None,
            min_obstacle_m=recorder.min_obstacle_distance_m if recorder is not None else None,
            steady=recorder.steady_over(DEFAULT_STEADY_WINDOW_S) if recorder is not None else None,
            setpoint_rate_hz=setpoint_rate, z_d_m=scenario.z_d_m, altitude_tolerance_m=status.altitude_tolerance_m,
            safety_distance_m=scenario.safety_distance_m, obstacle_clearance_m=scenario.min_obstacle_clearance_m,
            tracks=tick.tracks if tick is not None else (), target_lost=tick.target_lost if tick is not None else False)

    @staticmethod
    def _leader(status: FlightStatus) -> int | None:
        """The current leader: the latest tick's (after a failover), else the scenario's."""
        leader = status.tick.leader if status.tick is not None else status.scenario.leader
        return leader if leader < len(status.vehicles) else None

    def _measure_setpoint_rate(self, vehicles: list[Vehicle], vehicle_time: float | None) -> float | None:
        if not vehicles or vehicle_time is None:
            return None
        key = tuple(id(v) for v in vehicles)
        if key != self._setpoint_meter_key:  # another fleet: start measuring afresh
            self._setpoint_meter_key = key
            self._setpoint_rate = _RateMeter(self.window_s)
        sent = sum(v.setpoints.sent for v in vehicles) / len(vehicles)
        return self._setpoint_rate.update(vehicle_time, sent)

    def _row(self, status: FlightStatus, i: int, positions: list[Point | None], leader_pos: Point | None,
             now: float) -> VehicleRow:
        scenario = status.scenario
        vehicle = status.vehicles[i]
        adapter = status.adapters[i] if i < len(status.adapters) else None
        stats = status.link_stats[i] if i < len(status.link_stats) else None
        pos = positions[i]
        vel = vehicle.vel_mps
        sysid, compid = vehicle.system_id, vehicle.component_id
        neighbours: list[tuple[str, float]] = []
        if pos is not None:
            for j, other in enumerate(positions):
                if j != i and other is not None:
                    d = math.dist(other, pos)
                    if d <= scenario.field.r_alpha_m:
                        neighbours.append((_label(status.vehicles[j], j), d))
        in_formation = status.phase == FORMATION_PHASE
        mode_alert = vehicle.system_status in ALERT_STATES or vehicle.released is not None or (
            in_formation and not (vehicle.armed and adapter is not None and adapter.in_external_mode))
        heartbeat_age = message_rate = loss = dropped = None
        if stats is not None and sysid is not None and compid is not None:
            age = stats.heartbeat_age_s(sysid, compid)
            heartbeat_age = age if math.isfinite(age) else None
            meter = self._message_rates.setdefault(id(stats), _RateMeter(self.window_s))
            message_rate = meter.update(now, stats.rx_packets)
            loss = 100.0 * stats.loss_fraction((sysid, compid))
            dropped = stats.foreign_drops + vehicle.rejected_messages
        text = vehicle.last_statustext
        active = status.tick.active[i] if status.tick is not None and i < len(status.tick.active) else None
        leader = i == self._leader(status)
        return VehicleRow(
            index=i, label=_label(vehicle, i), system_id=sysid,
            autopilot=adapter.family if adapter is not None else "?", leader=leader,
            lost=status.lost is not None and i < len(status.lost) and bool(status.lost[i]),
            mode=adapter.mode if adapter is not None else "?", mode_alert=mode_alert, armed=vehicle.armed,
            landed=LANDED_NAMES.get(vehicle.landed_state, "?"), active=None if active is None else bool(active),
            pos_m=pos, speed_mps=math.hypot(*vel.tolist()) if vel is not None else None,
            altitude_error_m=pos[2] - scenario.z_d_m if pos is not None else None,
            leader_distance_m=(math.dist(pos, leader_pos)
                               if pos is not None and leader_pos is not None and not leader else None),
            neighbours=tuple(sorted(neighbours, key=lambda item: item[1])),
            heartbeat_age_s=heartbeat_age, message_rate_hz=message_rate, loss_pct=loss, dropped=dropped,
            battery_pct=vehicle.battery_remaining_pct, battery_v=vehicle.battery_voltage_v,
            statustext=text.text if text is not None else "", statustext_severity=text.severity if text else None)


def _label(vehicle: Vehicle, index: int) -> str:
    """How a vehicle is named on screen: its system id, or #index until it is bound."""
    return str(vehicle.system_id) if vehicle.system_id is not None else f"#{index}"


def status_line(snapshot: FleetSnapshot) -> str:
    """One line: the phase and its progress (formation: time, leader-target distance, closest pair)."""
    s = snapshot
    rows = s.vehicles
    if rows and s.phase == "taking off":
        up = sum(1 for r in rows
                 if r.altitude_error_m is not None and abs(r.altitude_error_m) <= s.altitude_tolerance_m)
        return f"taking off  {up}/{len(rows)} at z_d = {s.z_d_m:g} m"
    if rows and s.phase == "landing":
        return f"landing  {sum(1 for r in rows if r.armed)}/{len(rows)} still armed"
    if s.phase != FORMATION_PHASE or s.formation_time_s is None:
        return f"{s.phase}..."
    parts = [s.phase, f"t {s.formation_time_s:7.1f} s"]
    if s.leader_target_m is not None:
        parts.append(f"leader-target {s.leader_target_m:6.1f} m")
    positions = [np.array(r.pos_m) for r in rows if r.pos_m is not None]
    if len(positions) > 1:
        p = np.stack(positions)
        diff = p[:, None, :] - p[None, :, :]
        dist = np.sqrt((diff * diff).sum(axis=2))
        parts.append(f"min pair {float(dist[np.triu_indices(len(p), 1)].min()):6.1f} m")
    inactive = sum(1 for r in rows if r.active is False)
    if inactive:
        parts.append(f"{inactive} inactive")
    lost = [r.label for r in rows if r.lost]
    if lost:
        parts.append(f"lost {','.join(lost)}")
    return "  ".join(parts)
