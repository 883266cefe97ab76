"""Fly a scenario's formation over MAVLink (``gcs run``), on simulated or real vehicles.

Connect one link per vehicle (default ``udpout:127.0.0.1:<base port + i>``, what
``sitl-fleet`` serves), bind each to its autopilot, let each vehicle's adapter
(:mod:`gcs.flight.adapters`) take it to z_d, then fly the formation (:mod:`gcs.formation.controller`) and
land everyone: at the end of the scenario, on an error, or on Ctrl-C / SIGTERM.

Vehicle time is the clock. Formation time t = 0 when every vehicle holds z_d; tick k is due
when the leader's LOCAL_POSITION_NED reports vehicle time ≥ T0 + k/rate_hz, and uses the
latest measured state of every vehicle, so a fleet simulated at any speed-up flies the same
trajectory. Tick k evaluates the target and obstacle models at t = k/rate_hz exactly, as the
offline run does. A vehicle counts as inactive (no force, reference held) while its
position is older than :data:`gcs.flight.sampling.STALE_AFTER_S` of formation time or it is not
armed in its external mode (OFFBOARD / GUIDED).

Metrics (``--metrics-json``) have the schema of ``gcs simulate``, from the measured
positions (tilt from ATTITUDE), with ``model`` = "mavlink" and the vehicles' autopilots.

Watching: on a terminal the rich dashboard (:mod:`gcs.display.dashboard`), else a status line
every few seconds; ``--no-dashboard``: neither. ``--tlog PATH`` records every packet of
every link and the formation's ticks (:mod:`gcs.flight.flight_log`), for ``gcs replay`` and
pymavlink's tools; ``--plot DIR`` draws the paper's figures from the metrics (:mod:`gcs.record.plots`).

Signing: ``--signing-key`` (64 hex digits, a key file or a passphrase, as ``sitl-fleet``
takes it) signs everything the ground station sends and accepts only signed packets from
the vehicles (see :mod:`gcs.flight.vehicles` for why not even an unsigned HEARTBEAT).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import signal
import sys
import time
from collections.abc import Awaitable, Callable, Coroutine, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from gcs.record import plots
from gcs.display import report
from gcs.cli.args import positive_float
from gcs.flight.adapters import adapter_for
from gcs.flight.adapters.base import DEFAULT_COMMAND_RETRIES, PX4_TAKEOFF_METHODS, AutopilotAdapter, FlightSettings
from gcs.formation.controller import DEFAULT_RATE_HZ, FormationController, warm_up
from gcs.display.dashboard import Dashboard, StatusLines
from gcs.flight.fleet_view import FlightStatus
from gcs.flight.flight_log import FlightLog
from gcs.flight.health import DEFAULT_LOST_AFTER_S, FleetHealth
from gcs.flight.lag import AnswerLag
from gcs.record.metrics import MetricsRecorder, scenario_fields
from gcs.flight.sampling import FormationSampler
from gcs.scenarios.scenario import Scenario, ScenarioError, load_scenario
from gcs.flight.vehicles import DEFAULT_HEARTBEAT_TIMEOUT_S, GCS_SYSTEM_ID, Fleet, Vehicle, VehicleError
from protocol import busy_poll
from protocol.busy_poll import DEFAULT_SPIN_S
from protocol.connection import parse_connection
from protocol.frames import GeoPoint
from protocol.link import LinkError
from protocol.signing import signing_key_argument
from protocol.tlog import TlogError

DEFAULT_BASE_PORT = 14540
DEFAULT_SYSID_BASE = 1
DEFAULT_HOST = "127.0.0.1"
# time_boot_ms has 1 ms resolution: a report within this of a tick's due time counts for it.
TICK_TOLERANCE_S = 0.0015
# A tick waits for the reports of its time from every vehicle that was on time at the last tick,
# but for at most REPORT_GRACE_S of wall time after the first of them: a vehicle's burst of
# reports takes a fraction of that on loopback, and a lost report costs no more than that.
REPORT_GRACE_S = 0.001
# Nor past a vehicle's clock this far (vehicle time) beyond its due time: that tick's reports are
# not coming. Longer than the skew of the vehicles' clocks, shorter than a failsafe.
LATE_GRACE_S = 0.1
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

T = TypeVar("T")
logger = logging.getLogger(__name__)


class FlightFailed(RuntimeError):
    """The flight went wrong; the message is one line. ``metrics``: what was recorded, if anything."""

    def __init__(self, message: str, *, metrics: dict[str, Any] | None) -> None:
        super().__init__(message)
        self.metrics = metrics


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """How to reach the vehicles and fly.

    Attributes:
        urls: one connection string per vehicle, in scenario order.
        expected_system_ids: bind link i only to this system id (None entries: any autopilot).
        duration_s: formation time to fly, s (None: the scenario's).
        rate_hz: formation tick and setpoint rate, Hz of vehicle time.
        heartbeat_timeout_s: wall time to wait for each autopilot's first heartbeat.
        gcs_system_id: the ground station's own system id.
        signing_key: sign every link with this 32-byte key (None: unsigned); left out of the repr.
        leader_system_id: the vehicle that leads (None: the scenario's leader).
        px4_takeoff: how PX4 vehicles take off, see :class:`gcs.flight.adapters.base.FlightSettings`.
        lost_after_s: a vehicle unheard this long (vehicle time) is lost, see :mod:`gcs.flight.health`.
        command_retries: resends of a command that got no ACK.
        busy_poll: poll the links instead of sleeping while waiting, see :mod:`protocol.busy_poll`.
    """

    urls: tuple[str, ...]
    expected_system_ids: tuple[int | None, ...] | None = None
    duration_s: float | None = None
    rate_hz: float = DEFAULT_RATE_HZ
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S
    gcs_system_id: int = GCS_SYSTEM_ID
    signing_key: bytes | None = field(default=None, repr=False)
    leader_system_id: int | None = None
    px4_takeoff: str = "offboard"
    lost_after_s: float = DEFAULT_LOST_AFTER_S
    command_retries: int = DEFAULT_COMMAND_RETRIES
    busy_poll: bool = False

    def __post_init__(self) -> None:
        if not self.urls:
            raise ValueError("RunConfig.urls: at least one vehicle is needed")
        for url in self.urls:
            parse_connection(url)
        for name in ("rate_hz", "heartbeat_timeout_s", "lost_after_s") + (("duration_s",) if self.duration_s is not None else ()):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"RunConfig.{name} must be a positive number, got {value!r}")


def default_urls(count: int, *, base_port: int = DEFAULT_BASE_PORT, host: str = DEFAULT_HOST) -> tuple[str, ...]:
    """``udpout:HOST:base_port+i`` for vehicles 0..count-1, the ports ``sitl-fleet`` serves."""
    return tuple(f"udpout:{host}:{base_port + i}" for i in range(count))


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """Metrics (None if the formation never started), wall time, and whether it was interrupted."""

    metrics: dict[str, Any] | None
    wall_time_s: float
    interrupted: bool


class Display(Protocol):
    """Something that shows a flight while it flies (:mod:`gcs.display.dashboard`)."""

    async def follow(self, status: FlightStatus) -> None:
        """Show ``status`` until cancelled."""


class FormationFlight:
    """One ``gcs run``: connect, take off, fly the formation, land.

    Args:
        scenario: what to fly.
        config: links and rates.
        status: kept up to date for displays (default: a new one, :attr:`status`).
        log: records every packet of every link, and the formation's notes.
    """

    def __init__(self, scenario: Scenario, config: RunConfig, *, status: FlightStatus | None = None,
                 log: FlightLog | None = None) -> None:
        if len(config.urls) != scenario.vehicle_count:
            raise ValueError(f"scenario {scenario.name!r} has {scenario.vehicle_count} vehicles "
                             f"but {len(config.urls)} links were given")
        self.scenario = scenario
        self.config = config
        self.settings = FlightSettings(setpoint_rate_hz=config.rate_hz, px4_takeoff=config.px4_takeoff,
                                       command_retries=config.command_retries)
        self.status = status if status is not None else FlightStatus(scenario)
        self.status.altitude_tolerance_m = self.settings.altitude_tolerance_m
        self.log = log
        self.recorder: MetricsRecorder | None = None
        self._autopilots: list[str] = []
        self._fleet: Fleet | None = None
        self._phase_task: asyncio.Task[Any] | None = None
        self._landing = False
        self._interrupts = 0
        self.health: FleetHealth | None = None

    def interrupt(self) -> None:
        """Stop: the first call ends the flight and lands every vehicle, a second one abandons the landing."""
        self._interrupts += 1
        if self._phase_task is not None and (not self._landing or self._interrupts >= 2):
            self._phase_task.cancel()

    async def fly(self) -> RunResult:
        """Fly the whole flight; returns its metrics.

        Raises:
            FlightFailed: a vehicle could not be reached, refused, or failed, or landing failed.
        """
        wall0 = time.perf_counter()
        status = self.status
        status.phase = "connecting"
        warm_up(self.scenario, rate_hz=self.config.rate_hz)  # compile before any vehicle waits on us
        if self.log is not None:
            self.log.note_scenario(self.scenario.name)
        origin = self.scenario.origin
        try:
            fleet = await self._phase(Fleet.connect(
                self.config.urls, fleet_origin=GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m),
                expected_system_ids=self.config.expected_system_ids,
                heartbeat_timeout_s=self.config.heartbeat_timeout_s, gcs_system_id=self.config.gcs_system_id,
                packet_tap=self.log.tap if self.log is not None else None, signing_key=self.config.signing_key))
        except (VehicleError, LinkError) as exc:
            raise FlightFailed(str(exc), metrics=None) from None
        except asyncio.CancelledError:
            if self._cancelled_from_outside():
                raise
            return RunResult(metrics=None, wall_time_s=time.perf_counter() - wall0, interrupted=True)
        self._fleet = fleet
        status.vehicles = fleet.vehicles
        status.link_stats = [v.link.stats for v in fleet if v.link is not None]
        async with fleet:
            failure: str | None = None
            unexpected: Exception | None = None
            interrupted = False
            try:
                if self.config.leader_system_id is not None:
                    self.scenario = replace(self.scenario, leader=fleet.index_of(self.config.leader_system_id))
                    status.scenario = self.scenario
                adapters = [adapter_for(v, self.settings) for v in fleet]
                self._autopilots = [a.family for a in adapters]
                status.adapters = adapters
            except VehicleError as exc:
                raise FlightFailed(str(exc), metrics=None) from None
            try:
                await self._phase(self._take_off_and_fly(fleet, adapters))
            except (VehicleError, LinkError) as exc:
                failure = str(exc)
            except asyncio.CancelledError:
                if self._cancelled_from_outside():
                    raise
                interrupted = True
            except Exception as exc:  # a bug: land first, then let it surface
                unexpected = exc
            status.phase = "landing"
            self._landing = True
            landing_errors: list[str] = []
            try:
                landing_errors = await self._phase(self._land_all(adapters))
            except asyncio.CancelledError:
                if self._cancelled_from_outside():
                    raise
                landing_errors = ["abandoned on a second interrupt"]
                interrupted = True
            status.phase = "landed" if not landing_errors else "landing failed"
        if unexpected is not None:
            raise unexpected
        metrics = self._metrics()
        if failure is not None or landing_errors:
            parts = ([failure] if failure else []) + ([f"landing: {'; '.join(landing_errors)}"] if landing_errors else [])
            raise FlightFailed("; ".join(parts), metrics=metrics)
        return RunResult(metrics=metrics, wall_time_s=time.perf_counter() - wall0, interrupted=interrupted)

    async def _phase(self, coro: Coroutine[Any, Any, T]) -> T:
        """Run one interruptible phase as its own task (``interrupt`` cancels it, not us)."""
        task = asyncio.get_running_loop().create_task(coro)
        self._phase_task = task
        if self._interrupts and not self._landing:
            task.cancel()  # interrupted between two phases
        try:
            return await task
        finally:
            self._phase_task = None

    @staticmethod
    def _cancelled_from_outside() -> bool:
        task = asyncio.current_task()
        return task is not None and task.cancelling() > 0

    async def _take_off_and_fly(self, fleet: Fleet, adapters: list[AutopilotAdapter]) -> None:
        status = self.status
        status.phase = "preparing"
        await _all(a.prepare() for a in adapters)
        status.phase = "taking off"
        await _all(a.take_off(self.scenario.z_d_m) for a in adapters)
        status.phase = "formation"
        await self._formation(fleet, adapters)
        status.phase = "formation done"

    async def _formation(self, fleet: Fleet, adapters: list[AutopilotAdapter]) -> None:
        scenario = self.scenario
        n = len(fleet)
        rate_hz = self.config.rate_hz
        controller = FormationController(scenario, rate_hz=rate_hz)
        recorder = self.recorder = self.status.recorder = MetricsRecorder(scenario=scenario.name, vehicles=n,
                                                                          z_d_m=scenario.z_d_m)
        duration = scenario.duration_s if self.config.duration_s is None else self.config.duration_s
        dt = controller.dt_s
        ticks = max(1, round(duration * rate_hz))
        leader = fleet[scenario.leader]
        assert leader.local_position is not None
        for vehicle in fleet:
            vehicle.stream_setpoints(None)  # from now on every tick sends
        t0 = leader.local_position.time_s
        pos, vel = fleet.state()
        controller.start(0.0, pos, vel)
        sampler = FormationSampler(scenario, fleet, adapters, recorder, rate_hz=rate_hz,
                                   lost_after_s=self.config.lost_after_s)
        health = self.health = sampler.health
        self.status.lost = health.lost
        log = self.log
        if log is not None:
            log.note_start(rate_hz=rate_hz, system_ids=[v.system_id for v in fleet if v.system_id is not None],
                           leader_system_id=leader.system_id or 0)
        lag = AnswerLag(dt)
        completed = False
        try:
            for k in range(ticks + 1):
                due = t0 + k * dt - TICK_TOLERANCE_S
                await self._tick_due(fleet, health, due, due - dt)
                sample = self.status.tick = sampler.sample(k)
                for event in sample.events:
                    logger.warning("%s", event)
                if log is not None:
                    log.note_tick(k, time_s=max(health.leader_clock_s(), due))
                if k == ticks:
                    sampler.record(sample)
                    completed = True
                    break
                setpoints = controller.tick(sample.t_s, sample.pos_m, sample.vel_mps, sample.active,
                                            leader=sample.leader)
                fleet.send_setpoints(setpoints.pos_m, setpoints.vel_mps, setpoints.acc_mps2)
                said = lag.note(due + TICK_TOLERANCE_S, health.leader_clock_s())
                if said is not None:
                    logger.warning("%s", said)
                # Metrics after the setpoints: in lock-step the fleet waits for them, not for this.
                sampler.record(sample)
                recorder.count_setpoints(n)
        finally:
            if log is not None:
                log.note_end(completed=completed)

    @staticmethod
    async def _tick_due(fleet: Fleet, health: FleetHealth, due_s: float, previous_s: float) -> None:
        """Wait for the reports of the tick due at ``due_s`` (fleet clock; the last one was due at
        ``previous_s``): from every vehicle that reported the last tick's time and is neither lost
        nor released, so that no vehicle's position is one period old at the tick, but no more than
        :data:`REPORT_GRACE_S` of wall time after the first of them came (a report lost on the way,
        a vehicle gone silent: it is not waited for again until it has caught up), nor once a
        vehicle's clock is :data:`LATE_GRACE_S` past ``due_s``. The formation never stalls on one
        silent vehicle, the leader included."""
        loop = asyncio.get_running_loop()
        late_s = due_s + LATE_GRACE_S
        waiting = {i for i, v in enumerate(fleet)
                   if v.released is None and not health.lost[i] and previous_s <= health.position_clock_s(i) < due_s}
        first_s = loop.time() if any(health.position_clock_s(i) >= due_s for i in range(len(fleet))) else None

        def due(vehicle: Vehicle | None) -> bool:
            nonlocal first_s
            if vehicle is not None:
                i = health.index(vehicle)
                if health.position_clock_s(i) >= due_s:
                    waiting.discard(i)
                    if first_s is None:
                        first_s = loop.time()
                if health.clock_of(vehicle) >= late_s:
                    return True
            return first_s is not None and not waiting

        await fleet.when(due, what="the next position report",
                         give_up_at=lambda: None if first_s is None else first_s + REPORT_GRACE_S)

    async def _land_all(self, adapters: list[AutopilotAdapter]) -> list[str]:
        health = self.health
        if health is not None:
            for i in np.flatnonzero(health.lost):
                vehicle = adapters[i].vehicle
                if vehicle.released is None:
                    vehicle.release(f"lost: nothing heard for {health.age_s(int(i)):.1f} s")
        results = await asyncio.gather(*(a.land() for a in adapters), return_exceptions=True)
        errors = []
        for result in results:
            if isinstance(result, (VehicleError, LinkError)):
                errors.append(str(result))
            elif isinstance(result, BaseException):
                raise result
        return errors

    def _metrics(self) -> dict[str, Any] | None:
        if self.recorder is None:
            return None
        try:
            metrics = self.recorder.result()
        except ValueError:  # no sample yet
            return None
        metrics.update(model="mavlink", rate_hz=self.config.rate_hz, autopilots=self._autopilots,
                       links=list(self.config.urls),
                       released={v.name: v.released for v in self._fleet or () if v.released is not None},
                       **scenario_fields(self.scenario))
        return metrics


async def _all(coros: Iterable[Awaitable[None]]) -> None:
    """Run concurrently; on the first failure cancel the rest and raise that failure."""
    try:
        async with asyncio.TaskGroup() as group:
            for coro in coros:
                group.create_task(coro)  # type: ignore[arg-type]
    except BaseExceptionGroup as group_error:
        raise _first(group_error) from None


def _first(group: BaseExceptionGroup) -> BaseException:
    first = group.exceptions[0]
    return _first(first) if isinstance(first, BaseExceptionGroup) else first


async def watched(coro: Coroutine[Any, Any, T], status: FlightStatus, display: Display | None) -> T:
    """Await ``coro`` while ``display`` follows ``status``; the display stops (and draws its last) after."""
    if display is None:
        return await coro
    follower = asyncio.get_running_loop().create_task(display.follow(status))
    try:
        return await coro
    finally:
        follower.cancel()
        try:
            await follower
        except asyncio.CancelledError:
            if FormationFlight._cancelled_from_outside():
                raise


def run_flight(scenario: Scenario, config: RunConfig, *, display: Display | None = None,
               log: FlightLog | None = None) -> RunResult:
    """Fly ``scenario`` in a fresh event loop; SIGINT/SIGTERM land the vehicles (twice: abandon).

    Raises:
        FlightFailed: see :meth:`FormationFlight.fly`.
    """
    flight = FormationFlight(scenario, config, log=log)

    async def main() -> RunResult:
        loop = asyncio.get_running_loop()
        signals = (signal.SIGINT, signal.SIGTERM)
        for sig in signals:
            loop.add_signal_handler(sig, flight.interrupt)
        try:
            return await watched(flight.fly(), flight.status, display)
        finally:
            for sig in signals:
                loop.remove_signal_handler(sig)

    return busy_poll.run(main(), busy_poll=config.busy_poll)


def run_title(result: RunResult) -> str:
    """The first line of a MAVLink run's summary (it has metrics)."""
    m = result.metrics
    assert m is not None
    return (f"scenario {m['scenario']}: {m['vehicles']} vehicle(s) over MAVLink "
            f"({', '.join(sorted(set(m['autopilots'])))}), {m['sim_time_s']:.1f} s of formation in "
            f"{result.wall_time_s:.1f} s wall time{' (interrupted)' if result.interrupted else ''}")


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    """Write ``metrics`` as JSON; OSError on failure."""
    path.write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 1..65535, got {value}")
    return value


def _count(text: str) -> int:
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return int(text)


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a system id: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"system id must be within 1..255, got {value}")
    return value


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """The options ``gcs run`` and ``gcs demo`` share."""
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="formation time to fly, s (default: the scenario's)")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH", help="write the metrics to this JSON file")
    parser.add_argument("--no-dashboard", action="store_true",
                        help="no live display (default: the dashboard on a terminal, status lines otherwise)")
    parser.add_argument("--tlog", type=Path, metavar="PATH",
                        help="record every MAVLink packet sent and received to this .tlog (for gcs replay, "
                             "mavlogdump.py, MAVExplorer)")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's figures (PNG) to this directory")
    parser.add_argument("--rate-hz", type=positive_float, default=DEFAULT_RATE_HZ,
                        help=f"formation and setpoint rate, Hz of vehicle time (default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("--signing-key", type=signing_key_argument, metavar="KEY",
                        help="MAVLink 2 signing: 64 hex digits, a file holding them (keeps the key out of the process "
                             "list) or a passphrase (SHA-256, as MAVProxy); sign everything sent, accept only signed "
                             "packets")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs run``."""
    parser = subparsers.add_parser("run", help="fly a scenario over MAVLink (sitl-fleet or real vehicles)",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", help="packaged scenario name or path of a .toml file")
    parser.add_argument("--connect", action="extend", nargs="+", metavar="URL",
                        help="one connection string per vehicle, in scenario order "
                             "(default: udpout:127.0.0.1:BASE_PORT+i)")
    add_flight_arguments(parser)
    parser.add_argument("--base-port", type=_port, default=DEFAULT_BASE_PORT,
                        help=f"UDP port of vehicle 0 for the default links (default {DEFAULT_BASE_PORT})")
    parser.add_argument("--sysid-base", type=_sysid, default=DEFAULT_SYSID_BASE,
                        help=f"system id of vehicle 0 for the default links (default {DEFAULT_SYSID_BASE})")
    parser.add_argument("--heartbeat-timeout", type=positive_float, default=DEFAULT_HEARTBEAT_TIMEOUT_S,
                        metavar="S", help=f"wait this long for each autopilot (default {DEFAULT_HEARTBEAT_TIMEOUT_S:g} s)")
    parser.add_argument("--gcs-sysid", type=_sysid, default=GCS_SYSTEM_ID, metavar="SYSID",
                        help=f"the ground station's own system id (default {GCS_SYSTEM_ID})")
    parser.add_argument("--leader", type=_sysid, metavar="SYSID",
                        help="system id of the leader (default: the scenario's)")
    parser.add_argument("--lost-after", type=positive_float, default=DEFAULT_LOST_AFTER_S, metavar="S",
                        help="a vehicle unheard this long (vehicle time) is lost: out of the formation until it is "
                             f"heard again; a lost leader hands the lead on (default {DEFAULT_LOST_AFTER_S:g} s)")
    parser.add_argument("--command-retries", type=_count, default=DEFAULT_COMMAND_RETRIES, metavar="N",
                        help=f"resend a command this many times without an ACK (default {DEFAULT_COMMAND_RETRIES})")
    parser.add_argument("--px4-takeoff", choices=PX4_TAKEOFF_METHODS, default="offboard",
                        help="PX4: climb in OFFBOARD, or AUTO.TAKEOFF then OFFBOARD (default offboard)")
    parser.add_argument("--busy-poll", action="store_true",
                        help=f"poll the links for up to {DEFAULT_SPIN_S * 1000:g} ms before sleeping in each wait "
                             "(a core kept busy): the lowest latency to a sitl-fleet --lockstep --busy-poll on the "
                             "same machine")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
        n = scenario.vehicle_count
        if args.connect:
            urls, expected = tuple(args.connect), None
        else:
            urls = default_urls(n, base_port=args.base_port)
            expected = tuple(args.sysid_base + i for i in range(n))
        if len(urls) != n:
            raise ValueError(f"scenario {scenario.name!r} has {n} vehicles but --connect gave {len(urls)} URLs")
        if expected is not None and expected[-1] > 254:
            raise ValueError(f"--sysid-base {args.sysid_base}: system ids up to {expected[-1]} exceed 254")
        config = RunConfig(urls=urls, expected_system_ids=expected, duration_s=args.duration,
                           signing_key=args.signing_key,
                           rate_hz=args.rate_hz, heartbeat_timeout_s=args.heartbeat_timeout,
                           gcs_system_id=args.gcs_sysid, leader_system_id=args.leader, px4_takeoff=args.px4_takeoff,
                           lost_after_s=args.lost_after, command_retries=args.command_retries,
                           busy_poll=args.busy_poll)
    except (ScenarioError, ValueError) as exc:
        print(f"gcs run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return fly_and_report("gcs run", scenario,
                          lambda display, log: run_flight(scenario, config, display=display, log=log), args,
                          gcs_system_id=args.gcs_sysid)


def choose_display(dashboard: bool) -> Display | None:
    """The dashboard on a terminal, status lines on anything else, nothing without ``dashboard``."""
    if not dashboard:
        return None
    return Dashboard() if sys.stdout.isatty() else StatusLines()


def fly_and_report(prog: str, scenario: Scenario, fly: Callable[[Display | None, FlightLog | None], RunResult],
                   args: argparse.Namespace, *, gcs_system_id: int = GCS_SYSTEM_ID) -> int:
    """Run ``fly(display, log)`` with the options of :func:`add_flight_arguments`: write the metrics,
    the tlog and the figures, print the summary or one error line; the exit code."""
    if args.plot is not None:
        try:
            plots.require_matplotlib()
        except plots.PlotError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    try:
        log = FlightLog(args.tlog, system_id=gcs_system_id) if args.tlog is not None else None
    except TlogError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    failure: FlightFailed | None = None
    result: RunResult | None = None
    try:
        result = fly(choose_display(not args.no_dashboard), log)
        metrics = result.metrics
    except FlightFailed as exc:
        failure, metrics = exc, exc.metrics
    finally:
        if log is not None:
            log.close()
    if metrics is not None:
        try:
            if args.metrics_json is not None:
                write_metrics(args.metrics_json, metrics)
            if args.plot is not None:
                plots.write_figures(metrics, args.plot)
        except OSError as exc:
            print(f"{prog}: error: cannot write {exc.filename or args.metrics_json}: {exc.strerror or exc}",
                  file=sys.stderr)
            return EXIT_FAILED
        except plots.PlotError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return EXIT_FAILED
    if failure is not None:
        print(f"{prog}: error: {failure}", file=sys.stderr)
        return EXIT_FAILED
    assert result is not None
    if result.metrics is None:
        print(f"scenario {scenario.name}: the formation did not start")
    else:
        report.print_summary(run_title(result), result.metrics, scenario,
                             extra_rows=report.mavlink_rows(result.metrics))
    if log is not None:
        if log.error is not None:
            print(f"{prog}: error: {log.error}", file=sys.stderr)
            return EXIT_FAILED
        print(f"tlog: {log.path} ({log.tlog.rx_packets} packets received, {log.tlog.tx_packets} sent)")
    if result.interrupted:
        print(f"{prog}: interrupted; vehicles landed", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0
