"""Recompute a flight from its ``.tlog`` (``gcs replay``): the dashboard, or the metrics JSON.

The log must be one written by ``gcs run --tlog`` (or ``gcs demo --tlog``): its notes
(:mod:`gcs.flight.flight_log`) name the scenario, the vehicles' order, the start of the formation
and every tick. The replay feeds each vehicle's recorded packets into a
:class:`gcs.flight.vehicles.Vehicle`, the class the live flight uses (so LOCAL_POSITION_NED,
GPS_GLOBAL_ORIGIN / HOME_POSITION, ATTITUDE and HEARTBEAT become fleet-frame state exactly
as they did live), and samples the fleet with :class:`gcs.flight.sampling.FormationSampler` at
each recorded tick, from the state the packets before it gave: the metrics are the live
run's, except ``setpoints_sent``, which counts the setpoints actually recorded (the live run
also counts those it did not send to a released vehicle).

Scenario: the one the log names, or ``--scenario`` (needed when it was a file that is not
where the name finds it). A log truncated or damaged is replayed up to the damage, and the
replay says at which byte offset it stopped. Without ``--metrics-json``, on a terminal, the
dashboard plays the flight at its recorded pace (``--speed`` times faster).
"""
from __future__ import annotations

import argparse
import asyncio
import math
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from gcs.record import plots
from gcs.display import report
from gcs.cli.args import positive_float
from gcs.flight.adapters import adapter_for
from gcs.flight.adapters.base import AutopilotAdapter
from gcs.display.dashboard import Dashboard
from gcs.flight.fleet_view import FlightStatus
from gcs.flight.flight_log import Note, parse_note
from gcs.record.metrics import MetricsRecorder, scenario_fields
from gcs.flight.run import write_metrics
from gcs.flight.sampling import FormationSampler
from gcs.scenarios.scenario import Scenario, ScenarioError, load_scenario
from gcs.flight.vehicles import Fleet, Vehicle, VehicleError, is_autopilot_heartbeat
from protocol.frames import GeoPoint
from protocol.link import Message
from protocol.link_stats import LinkStats
from protocol.tlog import TlogDamaged, TlogError, TlogRecord, read_tlog

EXIT_USAGE = 2
# Pacing the dashboard: records closer than this to their due time are not waited for.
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
                self._on_setpoint(msg.target_system)
            return
        vehicle = self._vehicles.get(sysid)
        if vehicle is None:
            if is_autopilot_heartbeat(msg):
                self._add_vehicle(msg)
            return
        self._stats[sysid].record(msg, msg.get_header())
        vehicle.receive(msg)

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

    def _on_setpoint(self, target_system: int) -> None:
        vehicle = self._vehicles.get(target_system)
        if vehicle is not None:
            vehicle.setpoints_sent += 1
        if self._in_formation and self.status.recorder is not None:
            self.status.recorder.count_setpoints(1)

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
        self._sampler = FormationSampler(scenario, fleet, self._adapters, recorder, rate_hz=rate_hz)
        self.status.lost = self._sampler.health.lost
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
        metrics.update(model="mavlink", rate_hz=self._rate_hz, autopilots=[a.family for a in self._adapters],
                       replayed_from=str(self.path), **scenario_fields(self.scenario))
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


async def replay(path: Path, scenario: Scenario, *, dashboard: bool = False, speed: float = 1.0) -> ReplayResult:
    """Replay ``path``; with the dashboard, at the recorded pace times ``speed``, else as fast as it goes.

    Raises:
        ReplayError: see :meth:`FlightReplay.feed`; TlogError: the file cannot be read.
    """
    flight = FlightReplay(path, scenario)
    damage: list[TlogDamaged] = []
    follower = None
    if dashboard:
        # Rates on the dashboard are measured against the recorded wall clock.
        shown = Dashboard(clock=lambda: flight.now_s)
        follower = asyncio.get_running_loop().create_task(shown.follow(flight.status))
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


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs replay``."""
    parser = subparsers.add_parser("replay", help="recompute a flight's dashboard or metrics from its .tlog",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("tlog", type=Path, help="a .tlog written by gcs run --tlog")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH",
                        help="write the recomputed metrics to this JSON file (no dashboard)")
    parser.add_argument("--scenario", help="packaged scenario name or .toml path (default: the one the log names)")
    parser.add_argument("--speed", type=positive_float, default=1.0,
                        help="dashboard: play this many times faster than recorded (default 1)")
    parser.add_argument("--no-dashboard", action="store_true", help="no dashboard, replay as fast as possible")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's figures (PNG) to this directory")
    parser.set_defaults(handler=_replay)


def _replay(args: argparse.Namespace) -> int:
    try:
        if args.plot is not None:
            plots.require_matplotlib()
        scenario = scenario_of(args.tlog, args.scenario)
        show = args.metrics_json is None and not args.no_dashboard and sys.stdout.isatty()
        result = asyncio.run(replay(args.tlog, scenario, dashboard=show, speed=args.speed))
        if result.metrics is None:
            raise ReplayError(f"{args.tlog}: no formation tick recorded"
                              + (f" before the damage ({result.damage})" if result.damage else ""))
        if args.metrics_json is not None:
            write_metrics(args.metrics_json, result.metrics)
        if args.plot is not None:
            plots.write_figures(result.metrics, args.plot)
    except (ReplayError, TlogError, plots.PlotError) as exc:
        print(f"gcs replay: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"gcs replay: error: cannot write {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    m = result.metrics
    report.print_summary(f"replay of {args.tlog}: scenario {m['scenario']}, {m['vehicles']} vehicle(s) "
                         f"({', '.join(sorted(set(m['autopilots'])))}), {m['sim_time_s']:.1f} s of formation "
                         f"from {result.records} records", m, result.scenario, extra_rows=report.mavlink_rows(m))
    if result.damage is not None:
        print(f"gcs replay: {result.damage}; replayed up to there", file=sys.stderr)
    return 0

