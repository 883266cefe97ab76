"""Recompute a flight from its ``.tlog`` (``gcs replay``): its display, or its metrics.

The log must be one written by ``gcs run --tlog`` (or ``gcs demo --tlog``): its notes
(:mod:`gcs.flight.flight_log`) name the scenario, the vehicles' order, the start of the formation
and every tick. The replay feeds each vehicle's recorded packets into a
:class:`gcs.flight.vehicle.Vehicle`, the class the live flight uses (so LOCAL_POSITION_NED,
GPS_GLOBAL_ORIGIN / HOME_POSITION, ATTITUDE and HEARTBEAT become fleet-frame state exactly
as they did live), and samples the fleet with :class:`gcs.flight.sampling.FormationSampler` at
each recorded tick, from the state the packets before it gave: the metrics are the live
run's, except ``setpoints_sent``, which counts the setpoints actually recorded (the live run
also counts those it did not send to a released vehicle); ``setpoints``, the form, is read from
the type_mask of the formation's setpoints. The live world's reports (:mod:`gcs.flight.live_tracks`) are
taken at the points of the stream where they were recorded, on the same clock: its tracks, target
losses and ``metrics["live"]`` are the live run's.

Scenario: the one the log names, or one given (needed when it was a file that is not where
the name finds it). A log truncated or damaged is replayed up to the damage, and the replay
says at which byte offset it stopped. With a display (the command line's dashboard), the
flight plays at its recorded pace (``speed`` times faster). The command line is
:mod:`gcs.cli.replay`.
"""
from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Coroutine, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from gcs.defaults import DEFAULT_REPLAY_SPEED, SetpointForm
from gcs.environment.world import LiveWorld
from gcs.flight.adapters import adapter_for
from gcs.flight.adapters.base import AutopilotAdapter
from gcs.flight.fleet_view import FlightStatus
from gcs.flight.flight_log import Note, parse_note
from gcs.flight.live_tracks import TrackListener
from gcs.record.metrics import MetricsRecorder, scenario_fields
from gcs.record.verdict import judge
from gcs.flight.sampling import FormationSampler
from gcs.flight.setpoints import setpoint_form
from gcs.scenarios.scenario import Scenario, ScenarioError, load_scenario
from gcs.flight.fleet import Fleet
from gcs.flight.telemetry import is_autopilot_heartbeat
from gcs.flight.vehicle import Vehicle, VehicleError
from protocol.frames import GeoPoint
from protocol.link import Message
from protocol.link_stats import LinkStats
from protocol.tlog import TlogDamaged, TlogRecord, read_tlog

# Pacing the display: records closer than this to their due time are not waited for.
PACE_SLACK_S = 0.005


class ReplayError(Exception):
    """The log cannot be replayed (no scenario, no formation, unknown vehicles); one line."""


@dataclass(frozen=True, kw_only=True)
class ReplayResult:
    """What a replay gave: the metrics (None without a formation), where and why it stopped early."""

    scenario: Scenario
    metrics: dict[str, Any] | None
    records: int
    damage: TlogDamaged | None


class FlightReplay:
    """Replays one ``.tlog``, record by record (:meth:`feed`), into a :class:`FlightStatus`.

    Args:
        path: the log (for names in messages).
        scenario: the scenario flown.
    """

    def __init__(self, path: Path, scenario: Scenario) -> None:
        self.path = path
        self.scenario = scenario
        self.status = FlightStatus(scenario, phase="before the formation")
        self.now_s = 0.0  # the recorded wall time of the current record
        self.records = 0
        self._origin = GeoPoint(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
        self._vehicles: dict[int, Vehicle] = {}
        self._stats: dict[int, LinkStats] = {}
        self._gcs_system_id: int | None = None
        self._order: list[int] = []
        self._rate_hz = math.nan
        self._sampler: FormationSampler | None = None
        self._adapters: list[AutopilotAdapter] = []
        self._in_formation = False
        self._setpoint_form: SetpointForm | None = None
        self._world: LiveWorld | None = None
        self._listener: TrackListener | None = None

    def feed(self, record: TlogRecord) -> None:
        """Take one record: a vehicle's packet, the ground station's, or a note.

        Raises:
            ReplayError: the notes name a vehicle the log never heard, or an unknown autopilot.
        """
        self.now_s = record.time_s
        self.records += 1
        msg = record.message
        sysid = msg.get_srcSystem()
        note = parse_note(msg)
        if note is not None:
            self._gcs_system_id = sysid
            self._on_note(note)
            return
        if sysid == self._gcs_system_id:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self._on_setpoint(msg.target_system, msg.type_mask)
            return
        vehicle = self._vehicles.get(sysid)
        if vehicle is not None:
            self._stats[sysid].record(msg, msg.get_header())
            vehicle.receive(msg)
        elif is_autopilot_heartbeat(msg):
            self._add_vehicle(msg)
        if self._listener is not None and self._listener.wants(msg):
            self._listener.take(msg)  # after the vehicle, as the live link offers it to its subscriptions

    def _add_vehicle(self, heartbeat: Message) -> None:
        sysid = heartbeat.get_srcSystem()
        vehicle = Vehicle(f"{self.path.name} system {sysid}", fleet_origin=self._origin, expected_system_id=sysid)
        vehicle.bind(heartbeat)
        stats = LinkStats(lambda: self.now_s)
        stats.record(heartbeat, heartbeat.get_header())
        self._vehicles[sysid] = vehicle
        self._stats[sysid] = stats
        if not self._order:  # until the formation names the order, show them by system id
            ids = sorted(self._vehicles)
            self.status.vehicles = [self._vehicles[i] for i in ids]
            self.status.link_stats = [self._stats[i] for i in ids]

    def _on_setpoint(self, target_system: int, type_mask: int) -> None:
        vehicle = self._vehicles.get(target_system)
        if vehicle is not None:
            vehicle.setpoints.sent += 1
        if self._in_formation and self.status.recorder is not None:
            self.status.recorder.count_setpoints(1)
            self._setpoint_form = setpoint_form(type_mask) or self._setpoint_form

    def _on_note(self, note: Note) -> None:
        if note.kind == "order":
            self._order += note.system_ids
        elif note.kind == "start":
            self._start(note.rate_hz, note.system_ids[0])
        elif note.kind == "tick" and self._sampler is not None and self._in_formation:
            sample = self.status.tick = self._sampler.sample(note.tick)
            self._sampler.record(sample)
        elif note.kind in ("done", "stopped"):
            self._in_formation = False
            self.status.phase = "after the formation"

    def _start(self, rate_hz: float, leader_system_id: int) -> None:
        missing = [s for s in self._order if s not in self._vehicles]
        if missing or leader_system_id not in self._order:
            raise ReplayError(f"{self.path}: the formation names system(s) "
                              f"{', '.join(map(str, missing or [leader_system_id]))}, which the log never heard")
        if len(self._order) != self.scenario.vehicle_count:
            raise ReplayError(f"{self.path}: {len(self._order)} vehicles flew, but scenario {self.scenario.name!r} "
                              f"has {self.scenario.vehicle_count}; pass the right --scenario")
        fleet = Fleet([self._vehicles[s] for s in self._order])
        try:
            self._adapters = [adapter_for(v) for v in fleet]
        except VehicleError as exc:
            raise ReplayError(f"{self.path}: {exc}") from None
        scenario = self.scenario = replace(self.scenario, leader=self._order.index(leader_system_id))
        recorder = MetricsRecorder(scenario=scenario.name, vehicles=len(fleet), z_d_m=scenario.z_d_m)
        world = self._world = LiveWorld(scenario, formation_system_ids=set(self._order))
        leader_position = self._vehicles[leader_system_id].local_position
        world.clock_origin_s = leader_position.time_s if leader_position is not None else 0.0
        self._sampler = FormationSampler(scenario, fleet, self._adapters, recorder, rate_hz=rate_hz, world=world)
        health = self._sampler.health
        self._listener = TrackListener(world, origin=self._origin, clock_s=lambda: health.now_s)
        self.status.lost = health.lost
        self._rate_hz = rate_hz
        self._in_formation = True
        status = self.status
        status.scenario = scenario
        status.vehicles = fleet.vehicles
        status.adapters = self._adapters
        status.link_stats = [self._stats[s] for s in self._order]
        status.recorder = recorder
        status.phase = "formation"

    def metrics(self) -> dict[str, Any] | None:
        """The formation's metrics so far, in the schema of ``gcs run`` (None before its first tick)."""
        recorder = self.status.recorder
        if recorder is None:
            return None
        try:
            metrics = recorder.result()
        except ValueError:  # no tick yet
            return None
        clocks = self._sampler.clocks if self._sampler is not None else None
        metrics.update(model="mavlink", rate_hz=self._rate_hz, setpoints=self._setpoint_form,
                       autopilots=[a.family for a in self._adapters],
                       clock_rate_spread=clocks.worst_spread if clocks is not None else None,
                       replayed_from=str(self.path), **scenario_fields(self.scenario))
        if self._world is not None:
            metrics["live"] = self._world.summary(self._world.clock_origin_s + metrics["sim_time_s"])
        metrics["verdict"] = judge(metrics)
        return metrics

    async def aclose(self) -> None:
        """Stop the vehicles' watchdogs."""
        for vehicle in self._vehicles.values():
            await vehicle.aclose()


def _records(path: Path, damage: list[TlogDamaged]) -> Iterator[TlogRecord]:
    """The log's records; a damage found on the way is appended to ``damage`` and ends them."""
    try:
        yield from read_tlog(path)
    except TlogDamaged as exc:
        damage.append(exc)


def scenario_of(path: Path, scenario_arg: str | None) -> Scenario:
    """The scenario to replay ``path`` with: ``scenario_arg`` if given, else the one the log names.

    Raises:
        ReplayError: neither is usable; TlogError: the file cannot be read.
    """
    if scenario_arg is not None:
        try:
            return load_scenario(scenario_arg)
        except ScenarioError as exc:
            raise ReplayError(str(exc)) from None
    damage: list[TlogDamaged] = []
    for record in _records(path, damage):
        note = parse_note(record.message)
        if note is not None and note.kind == "scenario":
            try:
                return load_scenario(note.text)
            except ScenarioError as exc:
                raise ReplayError(f"{path} names scenario {note.text!r}, which cannot be loaded ({exc}); "
                                  f"pass --scenario") from None
        break  # the scenario note is the first record, or there is none
    if damage and damage[0].offset == 0:
        raise ReplayError(f"{path} is not a .tlog: {damage[0].reason} at byte offset 0")
    raise ReplayError(f"{path} names no scenario (not written by gcs run --tlog?); pass --scenario")


async def replay(path: Path, scenario: Scenario, *,
                 follow: Callable[[FlightStatus, Callable[[], float]], Coroutine[Any, Any, None]] | None = None,
                 speed: float = DEFAULT_REPLAY_SPEED) -> ReplayResult:
    """Replay ``path``; with ``follow(status, clock)`` (shows the flight until cancelled, its rates
    measured against ``clock``, the recorded wall time) at the recorded pace times ``speed``, else
    as fast as it goes.

    Raises:
        ReplayError: see :meth:`FlightReplay.feed`; TlogError: the file cannot be read.
    """
    flight = FlightReplay(path, scenario)
    damage: list[TlogDamaged] = []
    follower = None
    if follow is not None:
        follower = asyncio.get_running_loop().create_task(follow(flight.status, lambda: flight.now_s))
    try:
        wall0 = time.perf_counter()
        first_s: float | None = None
        for record in _records(path, damage):
            if follower is not None:
                first_s = record.time_s if first_s is None else first_s
                ahead_s = (record.time_s - first_s) / speed - (time.perf_counter() - wall0)
                if ahead_s > PACE_SLACK_S:
                    await asyncio.sleep(ahead_s)
            flight.feed(record)
    finally:
        if follower is not None:
            follower.cancel()
            try:
                await follower
            except asyncio.CancelledError:
                pass
        await flight.aclose()
    return ReplayResult(scenario=flight.scenario, metrics=flight.metrics(), records=flight.records,
                        damage=damage[0] if damage else None)
