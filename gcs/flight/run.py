"""Fly a scenario's formation over MAVLink (``gcs run``), on simulated or real vehicles.

Connect the links (default one per vehicle, ``udpout:127.0.0.1:<base port + i>``, what
``sitl-fleet`` serves; any link may carry several vehicles, :mod:`gcs.flight.roster`), bind each
vehicle to its autopilot, let each vehicle's adapter
(:mod:`gcs.flight.adapters`) take it to z_d, then fly the formation (:mod:`gcs.formation.controller`) and
land everyone: at the end of the scenario, on an error, or on Ctrl-C / SIGTERM / SIGHUP.

Vehicle time is the clock. Formation time t = 0 when every vehicle holds z_d; tick k is due
when the leader's LOCAL_POSITION_NED reports vehicle time ≥ T0 + k/rate_hz, and uses the
latest measured state of every vehicle, so a fleet simulated at any speed-up flies the same
trajectory. Tick k evaluates the target and obstacle models at t = k/rate_hz exactly, as the
offline run does. The vehicles' clocks need not agree: their offsets are taken at the start,
a vehicle's age is measured by arrival (:mod:`gcs.flight.health`), and clocks that run at
different rates (separate simulations at different speed-ups) stop the run with a clear
message (:mod:`gcs.flight.clocks`). A vehicle counts as inactive (no force, reference held) while its
position is older than :data:`gcs.flight.health.STALE_AFTER_S` of formation time or it is not
armed in its external mode (OFFBOARD / GUIDED).

Metrics (:attr:`RunResult.metrics`) have the schema of :func:`gcs.offline.simulate.simulate`, from
the measured positions (tilt from ATTITUDE), with ``model`` = "mavlink" and the vehicles' autopilots.

The live world (issue 18): every link's FOLLOW_TARGET, ADSB_VEHICLE and GLOBAL_POSITION_INT of
systems outside the formation, and those of the extra :attr:`RunConfig.track_urls` links, go to a
:class:`gcs.environment.world.LiveWorld` (:mod:`gcs.flight.live_tracks`): a live target the
scenario names, and every other track as a moving obstacle. Its figures are ``metrics["live"]``.

Signing: :attr:`RunConfig.signing_key` signs everything the ground station sends and accepts
only signed packets from the vehicles (see :mod:`gcs.flight.vehicle` for why not even an
unsigned HEARTBEAT). The command line is :mod:`gcs.cli.run`.
"""
from __future__ import annotations

import asyncio
import logging
import math
import signal
import time
from collections.abc import Awaitable, Coroutine, Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, TypeVar

import numpy as np

from gcs.defaults import (CODECS, DEFAULT_CODEC, DEFAULT_COMMAND_RETRIES, DEFAULT_HEARTBEAT_TIMEOUT_S, DEFAULT_LOST_AFTER_S,
                          DEFAULT_PX4_TAKEOFF, DEFAULT_RATE_HZ, DEFAULT_SETPOINT_FORM, SETPOINT_FORMS, Codec,
                          SetpointForm)
from gcs.environment.world import LiveWorld
from gcs.flight.adapters import adapter_for
from gcs.flight.adapters.base import AutopilotAdapter, FlightSettings, StartupTimeout
from gcs.formation.controller import FormationController, warm_up
from gcs.flight.clocks import ClockEvent, ClockMismatch
from gcs.flight.events import SetpointGapWarning
from gcs.flight.fleet_view import FlightStatus
from gcs.flight.flight_log import FlightLog
from gcs.flight.health import FleetHealth
from gcs.flight.lag import AnswerLag
from gcs.flight.live_tracks import TrackListener
from gcs.record.metrics import MetricsRecorder, scenario_fields
from gcs.record.verdict import judge
from gcs.flight.sampling import FormationSampler
from gcs.flight.startup import STARTUP_REPORT_INTERVAL_S, ReadinessStep, describe_progress, not_ready
from gcs.scenarios.live import TARGET_SOURCES, LiveTarget
from gcs.scenarios.scenario import Scenario
from gcs.flight.fleet import Fleet
from gcs.flight.roster import VehicleId
from gcs.flight.vehicle import Vehicle, VehicleError, open_gcs_link
from protocol import busy_poll
from protocol.connection import parse_connection
from protocol.defaults import DEFAULT_BASE_PORT, DEFAULT_HOST, GCS_SYSTEM_ID
from protocol.frames import GeoPoint
from protocol.link import LinkError
from protocol.track_report import SOURCE_GLOBAL_POSITION

# time_boot_ms has 1 ms resolution: a report within this of a tick's due time counts for it.
TICK_TOLERANCE_S = 0.0015
# A tick waits for the reports of its time from every vehicle that was on time at the last tick,
# but for at most REPORT_GRACE_S of wall time after the first of them: a vehicle's burst of
# reports takes a fraction of that on loopback, and a lost report costs no more than that.
REPORT_GRACE_S = 0.001
# Nor past a vehicle's clock this far (vehicle time) beyond its due time: that tick's reports are
# not coming. Longer than the skew of the vehicles' clocks, shorter than a failsafe.
LATE_GRACE_S = 0.1

T = TypeVar("T")
logger = logging.getLogger(__name__)


class FlightFailed(RuntimeError):
    """The flight went wrong; the message is one line. ``metrics``: what was recorded, if anything;
    ``setpoint_gap_warnings``: the lag warnings the flight gave before it failed."""

    def __init__(self, message: str, *, metrics: dict[str, Any] | None,
                 setpoint_gap_warnings: tuple[SetpointGapWarning, ...] = ()) -> None:
        super().__init__(message)
        self.metrics = metrics
        self.setpoint_gap_warnings = setpoint_gap_warnings


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """How to reach the vehicles and fly.

    Attributes:
        urls: the links: one connection string per vehicle, in scenario order, or fewer, each carrying
            any number of vehicles (see :mod:`gcs.flight.roster`).
        networks: the network of each URL (None: one network); vehicles are (network, system id).
        vehicle_ids: fly exactly these (network, system id), in scenario order (``--vehicles``).
        expected_system_ids: the system id each vehicle must have (None entries: any autopilot).
        duration_s: formation time to fly, s (None: the scenario's).
        rate_hz: formation tick and setpoint rate, Hz of vehicle time.
        heartbeat_timeout_s: the start-up limit: wall time, from the start of the run, by which every
            autopilot must be heard, ready to fly (GPS fix, EKF origin, position estimate: see
            :mod:`gcs.flight.startup`) and armed.
        gcs_system_id: the ground station's own system id.
        signing_key: sign every link with this 32-byte key (None: unsigned); left out of the repr.
        leader_system_id: the vehicle that leads (None: the scenario's leader).
        px4_takeoff: how PX4 vehicles take off, see :class:`gcs.flight.adapters.base.FlightSettings`.
        lost_after_s: a vehicle unheard this long (vehicle time) is lost, see :mod:`gcs.flight.health`.
        command_retries: resends of a command that got no ACK.
        busy_poll: poll the links instead of sleeping while waiting, see :mod:`protocol.busy_poll`.
        setpoints: what each formation setpoint carries: "full" (position, velocity, acceleration) or
            "position" (the paper's form), see :attr:`gcs.flight.setpoints.SetpointStream.form`.
        track_urls: links that carry only tracks (a live target's sender, a traffic receiver), besides
            the vehicles' own links, which are always listened to.
        codec: how the fleet's high-rate messages are framed, "batch" or "pymavlink" (see
            :data:`gcs.defaults.Codec` and :mod:`gcs.flight.fleet`); the flight is the same.
    """

    urls: tuple[str, ...]
    networks: tuple[str, ...] | None = None
    vehicle_ids: tuple[VehicleId, ...] | None = None
    expected_system_ids: tuple[int | None, ...] | None = None
    duration_s: float | None = None
    rate_hz: float = DEFAULT_RATE_HZ
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S
    gcs_system_id: int = GCS_SYSTEM_ID
    signing_key: bytes | None = field(default=None, repr=False)
    leader_system_id: int | None = None
    leader_network: str | None = None  # the leader's network (None: the first with leader_system_id)
    px4_takeoff: str = DEFAULT_PX4_TAKEOFF
    lost_after_s: float = DEFAULT_LOST_AFTER_S
    command_retries: int = DEFAULT_COMMAND_RETRIES
    busy_poll: bool = False
    setpoints: SetpointForm = DEFAULT_SETPOINT_FORM
    track_urls: tuple[str, ...] = ()
    codec: Codec = DEFAULT_CODEC

    def __post_init__(self) -> None:
        if not self.urls:
            raise ValueError("RunConfig.urls: at least one vehicle is needed")
        if self.setpoints not in SETPOINT_FORMS:
            raise ValueError(f"RunConfig.setpoints must be one of {', '.join(SETPOINT_FORMS)}, got {self.setpoints!r}")
        if self.codec not in CODECS:
            raise ValueError(f"RunConfig.codec must be one of {', '.join(CODECS)}, got {self.codec!r}")
        for url in self.urls + self.track_urls:
            parse_connection(url)
        if self.networks is not None and len(self.networks) != len(self.urls):
            raise ValueError(f"RunConfig.networks: {len(self.networks)} networks for {len(self.urls)} links")
        for name in ("rate_hz", "heartbeat_timeout_s", "lost_after_s") + (("duration_s",) if self.duration_s is not None else ()):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"RunConfig.{name} must be a positive number, got {value!r}")


def default_urls(count: int, *, base_port: int = DEFAULT_BASE_PORT, host: str = DEFAULT_HOST) -> tuple[str, ...]:
    """``udpout:HOST:base_port+i`` for vehicles 0..count-1, the ports ``sitl-fleet`` serves."""
    return tuple(f"udpout:{host}:{base_port + i}" for i in range(count))


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """Metrics (None if the formation never started), wall time, whether it was interrupted, and
    the setpoint-gap warnings the flight gave."""

    metrics: dict[str, Any] | None
    wall_time_s: float
    interrupted: bool
    setpoint_gap_warnings: tuple[SetpointGapWarning, ...] = ()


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
        if config.vehicle_ids is not None and len(config.vehicle_ids) != scenario.vehicle_count:
            raise ValueError(f"scenario {scenario.name!r} has {scenario.vehicle_count} vehicles "
                             f"but --vehicles names {len(config.vehicle_ids)}")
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
        self._startup_deadline_s = math.inf  # event-loop time; set when the flight starts
        self._landing = False
        self._interrupts = 0
        self.health: FleetHealth | None = None
        self._sampler: FormationSampler | None = None
        self._lag: AnswerLag | None = None
        self._planned_s = math.nan
        self.world: LiveWorld | None = None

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
        self._startup_deadline_s = asyncio.get_running_loop().time() + self.config.heartbeat_timeout_s
        status = self.status
        status.phase = "connecting"
        warm_up(self.scenario, rate_hz=self.config.rate_hz)  # compile before any vehicle waits on us
        if self.log is not None:
            self.log.note_scenario(self.scenario.name)
        origin = self.scenario.origin
        try:
            fleet = await self._phase(Fleet.connect(
                self.config.urls, fleet_origin=GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m),
                vehicle_count=self.scenario.vehicle_count, networks=self.config.networks,
                vehicle_ids=self.config.vehicle_ids, expected_system_ids=self.config.expected_system_ids,
                heartbeat_timeout_s=self.config.heartbeat_timeout_s, gcs_system_id=self.config.gcs_system_id,
                packet_tap=self.log.tap if self.log is not None else None, signing_key=self.config.signing_key,
                codec=self.config.codec))
        except (VehicleError, LinkError) as exc:
            raise FlightFailed(str(exc), metrics=None) from None
        except asyncio.CancelledError:
            if self._cancelled_from_outside():
                raise
            return RunResult(metrics=None, wall_time_s=time.perf_counter() - wall0, interrupted=True)
        self._fleet = fleet
        status.vehicles = fleet.vehicles
        status.link_stats = [v.link.stats for v in fleet if v.link is not None]
        try:
            track_links = [await open_gcs_link(url, on_message=_ignore, gcs_system_id=self.config.gcs_system_id,
                                               packet_tap=self.log.tap if self.log is not None else None)
                           for url in self.config.track_urls]
        except (LinkError, OSError) as exc:
            await fleet.aclose()
            raise FlightFailed(f"track link: {exc}", metrics=None) from None
        self.world = LiveWorld(self.scenario, formation_system_ids={v.system_id for v in fleet
                                                                    if v.system_id is not None})
        listener = TrackListener(self.world, origin=GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m),
                                 clock_s=lambda: self.health.now_s if self.health is not None else None)
        listener.attach([v.link for v in fleet if v.link is not None] + track_links)
        try:
            return await self._fly_fleet(fleet, wall0)
        finally:
            listener.detach()
            for link in track_links:
                await link.aclose()

    async def _fly_fleet(self, fleet: Fleet, wall0: float) -> RunResult:
        status = self.status
        async with fleet:
            failure: str | None = None
            unexpected: Exception | None = None
            interrupted = False
            try:
                if self.config.leader_system_id is not None:
                    self.scenario = replace(self.scenario, leader=fleet.index_of(self.config.leader_system_id,
                                                                                 self.config.leader_network))
                    status.scenario = self.scenario
                adapters = [adapter_for(v, self.settings) for v in fleet]
                self._autopilots = [a.family for a in adapters]
                status.adapters = adapters
            except VehicleError as exc:
                raise FlightFailed(str(exc), metrics=None, setpoint_gap_warnings=self._gap_warnings()) from None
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
            raise FlightFailed("; ".join(parts), metrics=metrics, setpoint_gap_warnings=self._gap_warnings())
        return RunResult(metrics=metrics, wall_time_s=time.perf_counter() - wall0, interrupted=interrupted,
                         setpoint_gap_warnings=self._gap_warnings())

    def _gap_warnings(self) -> tuple[SetpointGapWarning, ...]:
        """The fleet's setpoint-gap warnings so far, in the order they came (none before it is connected)."""
        return () if self._fleet is None else tuple(self._fleet.setpoint_gap_warnings)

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
        for adapter in adapters:
            adapter.startup_deadline_s = self._startup_deadline_s
        fleet_steps = [(a.vehicle, a.readiness) for a in adapters]
        reporter = asyncio.get_running_loop().create_task(self._report_startup(fleet_steps))
        try:
            try:
                await _all(a.prepare() for a in adapters)
            except StartupTimeout:
                raise StartupTimeout(not_ready(fleet_steps, self.config.heartbeat_timeout_s)) from None
            fleet.check_unique()  # before anyone climbs
            status.phase = "taking off"
            await _all(a.take_off(self.scenario.z_d_m) for a in adapters)
        finally:
            reporter.cancel()
        status.phase = "formation"
        await self._formation(fleet, adapters)
        status.phase = "formation done"

    async def _report_startup(self, fleet_steps: list[tuple[Vehicle, tuple[ReadinessStep, ...]]]) -> None:
        """Say how far the fleet is every :data:`STARTUP_REPORT_INTERVAL_S` until every vehicle is armed
        (on the dashboard's phase line while preparing; logged when it changed)."""
        said = None
        while not all(vehicle.armed for vehicle, _ in fleet_steps):
            await asyncio.sleep(STARTUP_REPORT_INTERVAL_S)
            text = describe_progress(fleet_steps)
            if self.status.phase.startswith("preparing"):
                self.status.phase = f"preparing: {text}"
            if text != said:
                logger.warning("start-up: %s", text)
                said = text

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
            vehicle.setpoints.form = self.config.setpoints
        t0 = leader.local_position.time_s
        pos, vel = fleet.state()
        controller.start(0.0, pos, vel)
        if self.world is not None:
            self.world.clock_origin_s = t0
        sampler = FormationSampler(scenario, fleet, adapters, recorder, rate_hz=rate_hz,
                                   lost_after_s=self.config.lost_after_s, world=self.world)
        self._sampler = sampler
        health = self.health = sampler.health
        self.status.lost = health.lost
        log = self.log
        if log is not None:
            log.note_start(rate_hz=rate_hz, system_ids=[v.system_id for v in fleet if v.system_id is not None],
                           leader_system_id=leader.system_id or 0)
        lag = self._lag = AnswerLag(dt)
        self._planned_s = ticks * dt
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
                    _say_clocks(sampler.record(sample))
                    completed = True
                    break
                setpoints = controller.tick(sample.t_s, sample.pos_m, sample.active,
                                            leader=sample.leader, surroundings=sample.surroundings)
                fleet.send_setpoints(setpoints.pos_m, setpoints.vel_mps, setpoints.acc_mps2)
                said = lag.note(due + TICK_TOLERANCE_S, health.leader_clock_s())
                if said is not None:
                    logger.warning("%s", said)
                # Metrics and clocks after the setpoints: in lock-step the fleet waits for them, not for this.
                _say_clocks(sampler.record(sample))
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
        fleet.take_telemetry()  # who was on time is read off every report received so far
        clock_s = health.position_clocks_s()
        flying = np.array([v.released is None for v in fleet], dtype=bool) & ~health.lost
        waiting = set(np.flatnonzero(flying & (previous_s <= clock_s) & (clock_s < due_s)).tolist())
        first_s = loop.time() if bool((clock_s >= due_s).any()) else None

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
        clocks = self._sampler.clocks if self._sampler is not None else None
        assert self._lag is not None  # the formation made it before its first sample
        gaps = sum(1 for w in self._gap_warnings() if w.beyond_timeout)
        metrics.update(model="mavlink", rate_hz=self.config.rate_hz, setpoints=self.config.setpoints,
                       autopilots=self._autopilots,
                       clock_rate_spread=clocks.worst_spread if clocks is not None else None,
                       links=list(self.config.urls),
                       released={v.name: v.released for v in self._fleet or () if v.released is not None},
                       drops=self._fleet.drops() if self._fleet is not None else {},
                       planned_time_s=self._planned_s,
                       lag={**self._lag.figures(), "setpoint_gaps_beyond_timeout": gaps},
                       **scenario_fields(self.scenario))
        if self.world is not None and self._sampler is not None:
            metrics["live"] = self.world.summary(self.world.clock_origin_s + metrics["sim_time_s"])
        metrics["verdict"] = judge(metrics)
        return metrics


def with_live_target(scenario: Scenario, source: str) -> Scenario:
    """``scenario`` following the live target ``source`` ("follow-target", "follow-target:SYSID" or
    "global-position:SYSID"), its other live settings the scenario's or the defaults.

    Raises:
        ValueError: a source that is none of those (one line).
    """
    kind, _, sysid = source.partition(":")
    if kind not in TARGET_SOURCES or (kind == SOURCE_GLOBAL_POSITION and not sysid):
        raise ValueError(f"--target-source {source!r}: expected follow-target, follow-target:SYSID or "
                         f"global-position:SYSID")
    if sysid and not (sysid.isdigit() and 1 <= int(sysid) <= 255):
        raise ValueError(f"--target-source {source!r}: the system id must be 1..255")
    spec = replace(scenario.live_target or LiveTarget(source=kind, system_id=None), source=kind,
                   system_id=int(sysid) if sysid else None)
    return replace(scenario, live_target=spec)


def _ignore(msg: object) -> None:
    """A track link's messages are all taken by its subscription (:mod:`gcs.flight.live_tracks`)."""


def _say_clocks(event: ClockEvent | None) -> None:
    """Log the clocks' event; one that says stop ends the formation (:class:`ClockMismatch`)."""
    if event is None:
        return
    logger.warning("%s", event)
    if event.stop:
        raise ClockMismatch(str(event))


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


# Ctrl-C, kill, and a closed terminal: each lands the vehicles (a second one abandons them).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def run_flight(scenario: Scenario, config: RunConfig, *, display: Display | None = None,
               log: FlightLog | None = None) -> RunResult:
    """Fly ``scenario`` in a fresh event loop; SIGINT/SIGTERM/SIGHUP land the vehicles (twice: abandon).

    Raises:
        FlightFailed: see :meth:`FormationFlight.fly`.
    """
    flight = FormationFlight(scenario, config, log=log)

    async def main() -> RunResult:
        loop = asyncio.get_running_loop()
        for sig in STOP_SIGNALS:
            loop.add_signal_handler(sig, flight.interrupt)
        try:
            return await watched(flight.fly(), flight.status, display)
        finally:
            for sig in STOP_SIGNALS:
                loop.remove_signal_handler(sig)

    return busy_poll.run(main(), busy_poll=config.busy_poll)
