"""Cost side by side: CPU-seconds per vehicle per simulated second of sitl-fleet, ArduCopter SITL and PX4 SIH.

``python -m benchmarks.autopilot_cost [--runs KIND:NxSPEEDUP ...] [--window 20] [--repeats 3]``

Each run starts N vehicles of one kind: ``sitl-fleet`` with either personality (``sitl-px4``,
``sitl-ardupilot``: one process for the N), or N real ArduCopter SITL (``arducopter``) or PX4
SITL with SIH (``px4``) instances, started by :mod:`benchmarks.peers`, at the speed-up asked
(``sitl-fleet --speedup``, ArduCopter ``--speedup``, PX4 ``--speed``). This process connects
to every vehicle as a ground station, with ``gcs run``'s own :class:`gcs.flight.fleet.Fleet`
and autopilot adapters: it asks for the streams they ask for (ArduCopter: LOCAL_POSITION_NED
20 Hz, ATTITUDE 10 Hz, GLOBAL_POSITION_INT 5 Hz, SYS_STATUS, EXTENDED_SYS_STATE and
GPS_RAW_INT 1 Hz; PX4: LOCAL_POSITION_NED 20 Hz, the rest as PX4 streams it unasked), arms,
takes off to :data:`HOVER_HEIGHT_M` above the start and holds there on a 20 Hz setpoint
stream. Then it measures ``--repeats`` consecutive windows of ``--window`` seconds of every
vehicle's own clock (its ``time_boot_ms``): the CPU time of each vehicle's whole process tree
(:func:`tree_cpu_s`) over the window, divided by the vehicle-seconds simulated in it. The
figure is the median over the windows. Runs go one after another, never two at once, so one
kind's load does not slow another's figures; the ground station's own CPU is given apart.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import os
import resource
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmarks import pair
from benchmarks.common import CLOCK_TICKS_PER_S, Table, reap, run_cli
from benchmarks.peers import DEFAULT_HOME, PeerNotFound, PeerSet, PeerStartError
from gcs.defaults import DEFAULT_RATE_HZ
from gcs.flight.adapters import adapter_for
from gcs.flight.adapters.base import CommandRefused
from gcs.flight.fleet import Fleet
from gcs.flight.run import default_urls
from gcs.flight.vehicle import Vehicle, VehicleError, VehicleTimeout
from gcs.scenarios.grid import grid_scenario_toml
from gcs.scenarios.scenario import load_scenario
from protocol.cli_types import positive_float, positive_int
from protocol.frames import GeoPoint

KINDS = {"sitl-px4": "sitl-fleet --autopilot px4", "sitl-ardupilot": "sitl-fleet --autopilot ardupilot",
         "arducopter": "ArduCopter SITL", "px4": "PX4 SIH"}
SITL_FLEET_AUTOPILOTS = {"sitl-px4": "px4", "sitl-ardupilot": "ardupilot"}
RUNS = ("sitl-px4:3x1", "sitl-ardupilot:3x1", "sitl-px4:3x4", "sitl-px4:100x1",
        "arducopter:3x1", "arducopter:3x4", "px4:3x1", "px4:1x4")
QUICK_RUNS = ("sitl-px4:1x4", "arducopter:1x4", "px4:1x4")
DEFAULT_WINDOW_S = 20.0
DEFAULT_REPEATS = 3
HOVER_HEIGHT_M = 5.0
HOVER_TOLERANCE_M = 1.0  # a vehicle still within this of its hover altitude after the windows was hovering
HEARTBEAT_TIMEOUT_S = 60.0  # wall: a firmware's first HEARTBEAT comes within seconds of its start
# Wall time for a vehicle to become armable and reach the hover: ArduCopter at 1x arms at about
# 43 s of its time (its EKF origin at 20 s, then "PreArm: Need Position Estimate"); a loaded machine is slower.
READY_TIMEOUT_S = 240.0
RETRY_WALL_S = 1.0  # between two attempts of a step the vehicle is not ready for yet
WINDOW_WALL_MARGIN_S = 30.0  # a window ends within window / speed-up + this much wall time, or fails


class AutopilotCostError(RuntimeError):
    """A run could not be measured (a process died, a vehicle stopped hovering, a window never ended)."""


@dataclass(frozen=True)
class Run:
    """One measurement: ``count`` vehicles of ``kind`` at ``speedup``; written ``KIND:COUNTxSPEEDUP``."""

    kind: str
    count: int
    speedup: float

    @classmethod
    def parse(cls, text: str) -> Run:
        """``"arducopter:3x4"`` -> Run("arducopter", 3, 4.0); ValueError saying the form otherwise."""
        kind, _, size = text.partition(":")
        count, _, speedup = size.partition("x")
        try:
            run = cls(kind, int(count), float(speedup))
        except ValueError:
            raise ValueError(f"expected KIND:COUNTxSPEEDUP (e.g. arducopter:3x4), got {text!r}") from None
        if kind not in KINDS or run.count < 1 or not (math.isfinite(run.speedup) and run.speedup > 0):
            raise ValueError(f"{text!r}: KIND is one of {', '.join(KINDS)}, COUNT ≥ 1, SPEEDUP > 0")
        return run

    def __str__(self) -> str:
        return f"{self.kind}:{self.count}x{self.speedup:g}"


@dataclass(frozen=True, kw_only=True)
class Window:
    """One measured window: vehicle seconds simulated (each on its own clock), wall and CPU seconds."""

    sim_s: tuple[float, ...]
    wall_s: float
    cpu_s: float  # every vehicle process tree together
    client_cpu_s: float  # this process: the ground station
    machine_cpu_s: float  # every core of the machine busy, whoever ran

    @property
    def cpu_per_vehicle_sim_s(self) -> float:
        """CPU-s per vehicle per simulated second."""
        return self.cpu_s / sum(self.sim_s)

    @property
    def client_cpu_per_vehicle_sim_s(self) -> float:
        return self.client_cpu_s / sum(self.sim_s)

    @property
    def slowest_speed(self) -> float:
        """Simulated seconds per wall second of the slowest vehicle."""
        return min(self.sim_s) / self.wall_s

    @property
    def cores(self) -> float:
        """CPU seconds per wall second of every vehicle process together."""
        return self.cpu_s / self.wall_s

    @property
    def other_cores(self) -> float:
        """CPU seconds per wall second of everything else on the machine (other users' work)."""
        return max(0.0, self.machine_cpu_s - self.cpu_s - self.client_cpu_s) / self.wall_s


@dataclass(frozen=True)
class RunCost:
    run: Run
    windows: tuple[Window, ...]

    def median(self, figure: Callable[[Window], float]) -> float:
        return statistics.median(figure(w) for w in self.windows)


def tree_cpu_s(root_pids: Sequence[int]) -> float:
    """CPU time (user + system) of the processes ``root_pids`` and all their descendants, s.

    Each process counts with its reaped children's time (``cutime``, ``cstime`` of
    /proc/PID/stat), so a launcher script, the binary it runs and the short-lived commands a
    firmware's start-up script runs (PX4's ``px4-<module>`` clients) all count, gone or not.

    Raises:
        AutopilotCostError: a root process is gone.
    """
    children: dict[int, list[int]] = defaultdict(list)
    own_s: dict[int, float] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", encoding="ascii", errors="replace") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue  # exited meanwhile
        pid = int(entry.name)
        children[int(fields[1])].append(pid)
        own_s[pid] = sum(int(ticks) for ticks in fields[11:15]) / CLOCK_TICKS_PER_S
    missing = [pid for pid in root_pids if pid not in own_s]
    if missing:
        raise AutopilotCostError(f"vehicle process {', '.join(map(str, missing))} is gone")
    total_s, pending = 0.0, list(root_pids)
    while pending:
        pid = pending.pop()
        total_s += own_s.get(pid, 0.0)
        pending += children.get(pid, ())
    return total_s


def machine_busy_s() -> float:
    """CPU time every core of the machine has been busy since boot, s (/proc/stat: all but idle and iowait)."""
    with open("/proc/stat", encoding="ascii") as f:
        user, nice, system, _idle, _iowait, irq, softirq, steal = (int(t) for t in f.readline().split()[1:9])
    return (user + nice + system + irq + softirq + steal) / CLOCK_TICKS_PER_S


def _own_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


async def _until_ready(step: Callable[[], Awaitable[None]], not_ready: tuple[type[Exception], ...],
                       deadline: float) -> None:
    """``step()``, again every :data:`RETRY_WALL_S` while it raises ``not_ready``, until ``deadline`` (monotonic)."""
    while True:
        try:
            await step()
            return
        except not_ready:
            if time.monotonic() + RETRY_WALL_S > deadline:
                raise
        await asyncio.sleep(RETRY_WALL_S)


async def hover(vehicle: Vehicle, *, deadline: float) -> float:
    """Take ``vehicle`` to :data:`HOVER_HEIGHT_M` above where it stands with its adapter; it holds there.
    Returns the altitude it holds (fleet frame, m).

    Until it is ready, the adapter's steps fail (ArduCopter sends no LOCAL_POSITION_NED before its
    EKF origin and refuses to arm before a position estimate): they are retried until ``deadline``.
    """
    adapter = adapter_for(vehicle)
    await _until_ready(adapter.prepare, (VehicleTimeout, CommandRefused), deadline)
    assert vehicle.pos_m is not None
    z_d_m = float(vehicle.pos_m[2]) + HOVER_HEIGHT_M
    await _until_ready(lambda: adapter.take_off(z_d_m), (CommandRefused,), deadline)
    return z_d_m


def _off_hover(vehicle: Vehicle, z_m: float) -> str | None:
    """Why ``vehicle`` is no longer hovering at fleet altitude ``z_m``, or None."""
    if vehicle.released is not None:
        return vehicle.released
    if not vehicle.armed:
        return "disarmed"
    assert vehicle.pos_m is not None
    if abs(vehicle.pos_m[2] - z_m) > HOVER_TOLERANCE_M:
        return f"{vehicle.pos_m[2] - z_m:+.1f} m from its hover altitude"
    return None


async def measure_window(fleet: Fleet, root_pids: Sequence[int], window_s: float, wall_limit_s: float) -> Window:
    """CPU of ``root_pids``' trees while every vehicle's own clock advances ``window_s``."""
    start_sim = [v.time_s for v in fleet]
    if None in start_sim:
        raise AutopilotCostError("a vehicle has sent no time-stamped message")
    start_cpu, start_client, start_machine = tree_cpu_s(root_pids), _own_cpu_s(), machine_busy_s()
    start_wall = time.monotonic()
    try:
        async with asyncio.timeout(wall_limit_s):
            await fleet.when(lambda _: all(v.time_s >= t0 + window_s for v, t0 in zip(fleet, start_sim)),
                             what=f"{window_s:g} s of every vehicle's time")
    except TimeoutError:
        raise AutopilotCostError(f"{window_s:g} s of vehicle time did not pass within {wall_limit_s:.0f} s "
                                 f"of wall time") from None
    cpu, client, machine, wall = tree_cpu_s(root_pids), _own_cpu_s(), machine_busy_s(), time.monotonic()
    return Window(sim_s=tuple(v.time_s - t0 for v, t0 in zip(fleet, start_sim)), wall_s=wall - start_wall,
                  cpu_s=cpu - start_cpu, client_cpu_s=client - start_client, machine_cpu_s=machine - start_machine)


async def fly_and_measure(urls: Sequence[str], *, origin: GeoPoint, expected_system_ids: Sequence[int] | None,
                          root_pids: Sequence[int], window_s: float, repeats: int,
                          speedup: float) -> tuple[Window, ...]:
    """Connect to every vehicle, make them all hover, and measure ``repeats`` windows of ``window_s``."""
    async with await Fleet.connect(urls, fleet_origin=origin, expected_system_ids=expected_system_ids,
                                   heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S) as fleet:
        deadline = time.monotonic() + READY_TIMEOUT_S
        hover_z_m = await asyncio.gather(*(hover(v, deadline=deadline) for v in fleet))
        wall_limit_s = window_s / speedup + WINDOW_WALL_MARGIN_S
        windows = tuple([await measure_window(fleet, root_pids, window_s, wall_limit_s) for _ in range(repeats)])
        left = [f"{v.name} ({problem})" for v, z_m in zip(fleet, hover_z_m) if (problem := _off_hover(v, z_m))]
        if left:
            raise AutopilotCostError(f"left the hover while measured: {', '.join(left)}")
        return windows


def measure_run(run: Run, *, window_s: float = DEFAULT_WINDOW_S, repeats: int = DEFAULT_REPEATS) -> RunCost:
    """Start ``run``'s vehicles, fly them to the hover, measure, stop them.

    Raises:
        PeerNotFound, PeerStartError: the firmware is not there or did not start.
        VehicleError: a vehicle did not reach the hover; AutopilotCostError: it could not be measured.
    """
    with contextlib.ExitStack() as stack:
        if run.kind in SITL_FLEET_AUTOPILOTS:
            workdir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="autopilot-cost-")))
            scenario = workdir / f"grid-{run.count}.toml"
            scenario.write_text(grid_scenario_toml(count=run.count), encoding="utf-8")
            fleet = pair.start_fleet(workdir, "cost", scenario, run.count, speedup=run.speedup,
                                     autopilot=SITL_FLEET_AUTOPILOTS[run.kind])
            stack.callback(reap, fleet.fleet)
            o = load_scenario(scenario).origin
            urls, sysids, pids = default_urls(run.count, base_port=fleet.base_port), None, [fleet.fleet.pid]
            origin = GeoPoint(o.lat_deg, o.lon_deg, o.alt_m)
        else:
            peers = stack.enter_context(PeerSet())
            started = (peers.arducopter(run.count, speedup=run.speedup) if run.kind == "arducopter"
                       else peers.px4(run.count, speed=run.speedup))
            urls, sysids, pids = [p.url for p in started], [p.sysid for p in started], [p.pid for p in started]
            origin = GeoPoint(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
        windows = asyncio.run(fly_and_measure(urls, origin=origin, expected_system_ids=sysids, root_pids=pids,
                                              window_s=window_s, repeats=repeats, speedup=run.speedup))
    return RunCost(run, windows)


def _spread(cost: RunCost, figure: Callable[[Window], float], digits: int) -> str:
    values = [figure(w) for w in cost.windows]
    text = f"{statistics.median(values):.{digits}f}"
    return text if len(values) == 1 else f"{text} ({min(values):.{digits}f}-{max(values):.{digits}f})"


def measure(runs: Sequence[str] = RUNS, *, window_s: float = DEFAULT_WINDOW_S,
            repeats: int = DEFAULT_REPEATS) -> Table:
    """Measure every run in turn; a run whose firmware is missing or fails is noted, not measured."""
    table = Table(f"Cost side by side: hovering at {HOVER_HEIGHT_M:g} m, one kind at a time",
                  ["vehicles", "N", "speed-up asked", "speed reached (slowest)", "CPU-s/vehicle/sim-s",
                   "cores used", "ground station CPU-s/vehicle/sim-s", "other work, cores"])
    load = os.getloadavg()[0]
    for text in runs:
        run = Run.parse(text)
        try:
            cost = measure_run(run, window_s=window_s, repeats=repeats)
        except (PeerNotFound, PeerStartError, VehicleError, AutopilotCostError) as exc:
            table.rows.append([KINDS[run.kind], str(run.count), f"{run.speedup:g}", "—", "—", "—", "—", "—"])
            table.notes.append(f"{run}: not measured: {' '.join(str(exc).split())[:400]}")
            continue
        table.rows.append([KINDS[run.kind], str(run.count), f"{run.speedup:g}",
                           f"{cost.median(lambda w: w.slowest_speed):.2f}",
                           _spread(cost, lambda w: w.cpu_per_vehicle_sim_s, 4),
                           f"{cost.median(lambda w: w.cores):.2f}",
                           f"{cost.median(lambda w: w.client_cpu_per_vehicle_sim_s):.4f}",
                           f"{cost.median(lambda w: w.other_cores):.2f}"])
    windows = f"{repeats} consecutive windows" if repeats > 1 else "one window"
    table.notes.append(
        f"each vehicle armed, climbed {HOVER_HEIGHT_M:g} m and held there on {DEFAULT_RATE_HZ:g} Hz setpoints "
        "from this process (gcs.flight's Fleet and autopilot adapters, asking for the streams gcs run asks for); then "
        f"{windows} of {window_s:g} s of every vehicle's own time (time_boot_ms): the vehicle processes' CPU "
        "over the vehicle-seconds simulated, median (lowest-highest) of the windows")
    table.notes.append("CPU of each vehicle's whole process tree (launcher, binary, children) from /proc, in "
                       f"{1000 / CLOCK_TICKS_PER_S:g} ms ticks; the firmware runs one process per vehicle, "
                       "sitl-fleet one for all N, so its cost per vehicle falls with N (benchmarks.fleet_scale "
                       "measures N = 10-500)")
    table.notes.append("the runs went one after another, one kind at a time, so none slowed another's figures; "
                       "speed reached: simulated seconds per wall second of the slowest vehicle; ground station: "
                       "this process's CPU over the same vehicle-seconds; other work: the machine's busy CPU "
                       "(/proc/stat) less the vehicles' and the ground station's, in cores")
    table.notes.append(f"load average before / after: {load:.1f} / {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    def run_spec(text: str) -> str:
        try:
            return str(Run.parse(text))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parser.add_argument("--runs", nargs="+", type=run_spec, default=list(RUNS), metavar="KIND:NxSPEEDUP",
                        help=f"KIND one of {', '.join(KINDS)} (default {' '.join(RUNS)})")
    parser.add_argument("--window", type=positive_float, default=DEFAULT_WINDOW_S,
                        help=f"seconds of vehicle time per window (default {DEFAULT_WINDOW_S:g})")
    parser.add_argument("--repeats", type=positive_int, default=DEFAULT_REPEATS,
                        help=f"windows per run, the median is shown (default {DEFAULT_REPEATS})")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.runs, window_s=args.window, repeats=args.repeats)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
