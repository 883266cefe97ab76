"""Fly a scenario's formation over MAVLink (``gcs run``), on simulated or real vehicles.

Connect one link per vehicle (default ``udpout:127.0.0.1:<base port + i>``, what
``sitl-fleet`` serves), bind each to its autopilot, let each vehicle's adapter
(:mod:`gcs.adapters`) take it to z_d, then fly the formation (:mod:`gcs.controller`) and
land everyone: at the end of the scenario, on an error, or on Ctrl-C / SIGTERM.

Vehicle time is the clock. Formation time t = 0 when every vehicle holds z_d; tick k is due
when the leader's LOCAL_POSITION_NED reports vehicle time ≥ T0 + k/rate_hz, and uses the
latest measured state of every vehicle, so a fleet simulated at any speed-up flies the same
trajectory. Tick k evaluates the target and obstacle models at t = k/rate_hz exactly, as the
offline run does. A vehicle counts as inactive (no force, reference held) while its
position is older than ``STALE_AFTER_S`` of formation time or it is not armed in its
external mode (OFFBOARD / GUIDED).

Metrics (``--metrics-json``) have the schema of ``gcs simulate``, from the measured
positions (tilt from ATTITUDE), with ``model`` = "mavlink" and the vehicles' autopilots.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import signal
import sys
import time
from collections.abc import Awaitable, Callable, Coroutine, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from gcs.adapters import AutopilotAdapter, FlightSettings, adapter_for
from gcs.controller import DEFAULT_RATE_HZ, FormationController
from gcs.metrics import MetricsRecorder
from gcs.scenario import Scenario, ScenarioError, load_scenario
from gcs.simulate import SimulationResult, summary_lines
from gcs.vehicles import DEFAULT_HEARTBEAT_TIMEOUT_S, Fleet, VehicleError
from protocol.connection import parse_connection
from protocol.frames import GeoPoint
from protocol.link import LinkError

DEFAULT_BASE_PORT = 14540
DEFAULT_SYSID_BASE = 1
DEFAULT_HOST = "127.0.0.1"
STATUS_INTERVAL_S = 0.5
STALE_AFTER_S = 1.0
# time_boot_ms has 1 ms resolution: a report within this of a tick's due time counts for it.
TICK_TOLERANCE_S = 0.0015
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

T = TypeVar("T")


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
    """

    urls: tuple[str, ...]
    expected_system_ids: tuple[int | None, ...] | None = None
    duration_s: float | None = None
    rate_hz: float = DEFAULT_RATE_HZ
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S

    def __post_init__(self) -> None:
        if not self.urls:
            raise ValueError("RunConfig.urls: at least one vehicle is needed")
        for url in self.urls:
            parse_connection(url)
        for name in ("rate_hz", "heartbeat_timeout_s") + (("duration_s",) if self.duration_s is not None else ()):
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


@dataclass
class _Snapshot:
    """What the status line shows; written by the flight, read twice a second."""

    phase: str = "connecting"
    t_s: float | None = None
    pos_m: np.ndarray | None = None
    target_m: np.ndarray | None = None
    active: np.ndarray | None = None


class FormationFlight:
    """One ``gcs run``: connect, take off, fly the formation, land.

    Args:
        scenario: what to fly.
        config: links and rates.
        on_status: called at most every ``STATUS_INTERVAL_S`` wall seconds with a one-line
            status (phase, formation time, leader-target and closest-pair distances).
    """

    def __init__(self, scenario: Scenario, config: RunConfig, *,
                 on_status: Callable[[str], None] | None = None) -> None:
        if len(config.urls) != scenario.vehicle_count:
            raise ValueError(f"scenario {scenario.name!r} has {scenario.vehicle_count} vehicles "
                             f"but {len(config.urls)} links were given")
        self.scenario = scenario
        self.config = config
        self.settings = FlightSettings(setpoint_rate_hz=config.rate_hz)
        self.on_status = on_status
        self.recorder: MetricsRecorder | None = None
        self.snapshot = _Snapshot()
        self._autopilots: list[str] = []
        self._fleet: Fleet | None = None
        self._phase_task: asyncio.Task[Any] | None = None
        self._landing = False
        self._interrupts = 0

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
        status = asyncio.get_running_loop().create_task(self._report_status()) if self.on_status else None
        try:
            return await self._fly(wall0)
        finally:
            if status is not None:
                status.cancel()

    async def _fly(self, wall0: float) -> RunResult:
        origin = self.scenario.origin
        try:
            fleet = await self._phase(Fleet.connect(
                self.config.urls, fleet_origin=GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m),
                expected_system_ids=self.config.expected_system_ids,
                heartbeat_timeout_s=self.config.heartbeat_timeout_s))
        except (VehicleError, LinkError) as exc:
            raise FlightFailed(str(exc), metrics=None) from None
        except asyncio.CancelledError:
            if self._cancelled_from_outside():
                raise
            return RunResult(metrics=None, wall_time_s=time.perf_counter() - wall0, interrupted=True)
        self._fleet = fleet
        async with fleet:
            failure: str | None = None
            unexpected: Exception | None = None
            interrupted = False
            try:
                adapters = [adapter_for(v, self.settings) for v in fleet]
                self._autopilots = [a.family for a in adapters]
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
            self.snapshot.phase = "landing"
            self._landing = True
            landing_errors: list[str] = []
            try:
                landing_errors = await self._phase(self._land_all(adapters))
            except asyncio.CancelledError:
                if self._cancelled_from_outside():
                    raise
                landing_errors = ["abandoned on a second interrupt"]
                interrupted = True
            self.snapshot.phase = "landed" if not landing_errors else "landing failed"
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
        self.snapshot.phase = "preparing"
        await _all(a.prepare() for a in adapters)
        self.snapshot.phase = "taking off"
        await _all(a.take_off(self.scenario.z_d_m) for a in adapters)
        self.snapshot.phase = "formation"
        await self._formation(fleet, adapters)
        self.snapshot.phase = "formation done"

    async def _formation(self, fleet: Fleet, adapters: list[AutopilotAdapter]) -> None:
        scenario = self.scenario
        n = len(fleet)
        controller = FormationController(scenario, rate_hz=self.config.rate_hz)
        recorder = self.recorder = MetricsRecorder(scenario=scenario.name, vehicles=n, z_d_m=scenario.z_d_m)
        duration = scenario.duration_s if self.config.duration_s is None else self.config.duration_s
        dt = controller.dt_s
        ticks = max(1, round(duration * self.config.rate_hz))
        stale_ticks = max(1, math.ceil(STALE_AFTER_S * self.config.rate_hz))
        leader = fleet[scenario.leader]
        assert leader.local_position is not None
        for vehicle in fleet:
            vehicle.stream_setpoints(None)  # from now on every tick sends
        t0 = leader.local_position.time_s
        pos, vel = fleet.state()
        controller.start(0.0, pos, vel)
        updates = [v.position_updates for v in fleet]
        fresh_at = [0] * n
        active = np.ones(n, dtype=bool)
        tilt = np.zeros(n)
        for k in range(ticks + 1):
            due = t0 + k * dt - TICK_TOLERANCE_S
            if leader.local_position.time_s < due:
                await leader.when(lambda v, due=due: v.local_position.time_s >= due, timeout_s=math.inf,
                                  what="the leader's next position report")
            t = k * dt
            pos, vel = fleet.state()
            for i, (vehicle, adapter) in enumerate(zip(fleet, adapters)):
                if vehicle.position_updates != updates[i]:
                    recorder.count_telemetry(vehicle.position_updates - updates[i])
                    updates[i] = vehicle.position_updates
                    fresh_at[i] = k
                active[i] = k - fresh_at[i] < stale_ticks and vehicle.armed and adapter.in_external_mode
                tilt[i] = vehicle.tilt_rad if vehicle.tilt_rad is not None else 0.0
            target = controller.target_pos_m(t)
            recorder.record(t, pos, target_pos_m=target, leader=scenario.leader, active=active, tilt_rad=tilt,
                            obstacle_pos_m=controller.obstacle_pos_m(t))
            self.snapshot.t_s, self.snapshot.pos_m, self.snapshot.target_m = t, pos, target
            self.snapshot.active = active.copy()
            if k == ticks:
                break
            setpoints = controller.tick(t, pos, vel, active)
            fleet.send_setpoints(setpoints.pos_m, setpoints.vel_mps, setpoints.acc_mps2)
            recorder.count_setpoints(n)

    async def _land_all(self, adapters: list[AutopilotAdapter]) -> list[str]:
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
                       links=list(self.config.urls))
        return metrics

    async def _report_status(self) -> None:
        assert self.on_status is not None
        while True:
            self.on_status(self.status_line())
            await asyncio.sleep(STATUS_INTERVAL_S)

    def status_line(self) -> str:
        """One line: the phase and its progress (formation: time, leader-target distance, closest pair)."""
        s = self.snapshot
        fleet = self._fleet
        if fleet is not None and s.phase == "taking off":
            tol = self.settings.altitude_tolerance_m
            up = sum(1 for v in fleet if v.pos_m is not None and abs(v.pos_m[2] - self.scenario.z_d_m) <= tol)
            return f"taking off  {up}/{len(fleet)} at z_d = {self.scenario.z_d_m:g} m"
        if fleet is not None and s.phase == "landing":
            return f"landing  {sum(1 for v in fleet if v.armed)}/{len(fleet)} still armed"
        if s.phase != "formation" or s.t_s is None or s.pos_m is None or s.target_m is None:
            return f"{s.phase}..."
        leader = self.scenario.leader
        parts = [f"{s.phase}", f"t {s.t_s:7.1f} s",
                 f"leader-target {float(np.linalg.norm(s.pos_m[leader] - s.target_m)):6.1f} m"]
        if len(s.pos_m) > 1:
            diff = s.pos_m[:, None, :] - s.pos_m[None, :, :]
            dist = np.sqrt((diff * diff).sum(axis=2))
            parts.append(f"min pair {float(dist[np.triu_indices(len(s.pos_m), 1)].min()):6.1f} m")
        if s.active is not None and not s.active.all():
            parts.append(f"{int((~s.active).sum())} inactive")
        return "  ".join(parts)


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


class StatusPrinter:
    """Writes status lines to a stream: rewritten in place on a terminal, one per line otherwise."""

    def __init__(self, stream: Any = None) -> None:
        self.stream = stream if stream is not None else sys.stdout
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._dirty = False

    def __call__(self, line: str) -> None:
        if self._tty:
            self.stream.write(f"\r{line}\x1b[K")
            self._dirty = True
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the line being rewritten."""
        if self._dirty:
            self.stream.write("\n")
            self.stream.flush()
            self._dirty = False


def run_flight(scenario: Scenario, config: RunConfig, *,
               on_status: Callable[[str], None] | None = None) -> RunResult:
    """Fly ``scenario`` in a fresh event loop; SIGINT/SIGTERM land the vehicles (twice: abandon).

    Raises:
        FlightFailed: see :meth:`FormationFlight.fly`.
    """
    flight = FormationFlight(scenario, config, on_status=on_status)

    async def main() -> RunResult:
        loop = asyncio.get_running_loop()
        signals = (signal.SIGINT, signal.SIGTERM)
        for sig in signals:
            loop.add_signal_handler(sig, flight.interrupt)
        try:
            return await flight.fly()
        finally:
            for sig in signals:
                loop.remove_signal_handler(sig)

    return asyncio.run(main())


def summary(scenario: Scenario, result: RunResult) -> list[str]:
    """A short human-readable summary of a MAVLink run."""
    m = result.metrics
    if m is None:
        return [f"scenario {scenario.name}: the formation did not start"]
    head = (f"scenario {m['scenario']}: {m['vehicles']} vehicle(s) over MAVLink ({', '.join(sorted(set(m['autopilots'])))}), "
            f"{m['sim_time_s']:.1f} s of formation in {result.wall_time_s:.1f} s wall time"
            f"{' (interrupted)' if result.interrupted else ''}")
    lines = summary_lines(scenario, SimulationResult(metrics=m, wall_time_s=result.wall_time_s))[1:]
    return [head, *lines, f"  setpoints sent: {m['setpoints_sent']}, position reports: {m['telemetry_received']}"]


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    """Write ``metrics`` as JSON; OSError on failure."""
    path.write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 1..65535, got {value}")
    return value


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a system id: {text!r}") from None
    if not 1 <= value <= 254:
        raise argparse.ArgumentTypeError(f"system id must be within 1..254, got {value}")
    return value


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """The options ``gcs run`` and ``gcs demo`` share."""
    parser.add_argument("--duration", type=_positive_float, metavar="S",
                        help="formation time to fly, s (default: the scenario's)")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH", help="write the metrics to this JSON file")
    parser.add_argument("--no-dashboard", action="store_true", help="no live status line")
    parser.add_argument("--rate-hz", type=_positive_float, default=DEFAULT_RATE_HZ,
                        help=f"formation and setpoint rate, Hz of vehicle time (default {DEFAULT_RATE_HZ:g})")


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
    parser.add_argument("--heartbeat-timeout", type=_positive_float, default=DEFAULT_HEARTBEAT_TIMEOUT_S,
                        metavar="S", help=f"wait this long for each autopilot (default {DEFAULT_HEARTBEAT_TIMEOUT_S:g} s)")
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
                           rate_hz=args.rate_hz, heartbeat_timeout_s=args.heartbeat_timeout)
    except (ScenarioError, ValueError) as exc:
        print(f"gcs run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return fly_and_report("gcs run", scenario, lambda on_status: run_flight(scenario, config, on_status=on_status),
                          metrics_json=args.metrics_json, dashboard=not args.no_dashboard)


def fly_and_report(prog: str, scenario: Scenario, fly: Callable[[Callable[[str], None] | None], RunResult], *,
                   metrics_json: Path | None, dashboard: bool) -> int:
    """Run ``fly(on_status)``, write the metrics, print the summary or one error line; the exit code."""
    printer = StatusPrinter() if dashboard else None
    failure: FlightFailed | None = None
    result: RunResult | None = None
    try:
        result = fly(printer)
        metrics = result.metrics
    except FlightFailed as exc:
        failure, metrics = exc, exc.metrics
    finally:
        if printer is not None:
            printer.close()
    if metrics_json is not None and metrics is not None:
        try:
            write_metrics(metrics_json, metrics)
        except OSError as exc:
            print(f"{prog}: error: cannot write {metrics_json}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_FAILED
    if failure is not None:
        print(f"{prog}: error: {failure}", file=sys.stderr)
        return EXIT_FAILED
    assert result is not None
    print("\n".join(summary(scenario, result)))
    if result.interrupted:
        print(f"{prog}: interrupted; vehicles landed", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0
