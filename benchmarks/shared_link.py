"""One link per vehicle against one shared link: what each costs, and how large a fleet each holds in real time.

``python -m benchmarks.shared_link [--count 250] [--counts 100 250 500 1000] [--duration 60]
[--lockstep-duration 1000]``.

Layouts, the same grid formation (``gcs scenario grid``) flown by one ``sitl-fleet`` and one
``gcs run``:

* **per-vehicle**: vehicle i on UDP port base+i, one ``udpout`` link each (today's default);
  past one network's system ids, the links grouped as networks (``--network nK=URL,...``);
* **shared**: every vehicle of a network behind one port (``sitl-fleet --shared-port P``,
  network k on P+k), one ``udpout`` link per network (``--connect`` or ``--network``), the
  fleet's and the ground station's frames packed several to a datagram.

Tables: CPU per vehicle per simulated second of each process at ``--count`` vehicles in real
time, both layouts in the same run; for each layout the largest of ``--counts`` that holds real
time (real-time factor ≥ 0.98 over the whole run, every vehicle ≥ 19 Hz of setpoints, no
vehicle lost or released, gcs run exits 0); and paper-seven-continuous for
``--lockstep-duration`` s in lock-step, both layouts (wall time, CPU of each process).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from benchmarks import pair
from benchmarks.common import Table, load_average, run_cli
from benchmarks.fleet_scale import TARGET_STREAMS
from gcs.flight.demo import free_udp_base
from gcs.scenarios.grid import grid_scenario_toml
from gcs.scenarios.scenario import load_scenario

LAYOUTS = ("per-vehicle", "shared")
REAL_TIME_FACTOR = 0.98
SETPOINT_HZ = 19.0
LOCKSTEP_SCENARIO = "paper-seven-continuous"


def network_count(count: int) -> int:
    """How many networks ``sitl-fleet`` makes of ``count`` vehicles (system ids from 1: 254 a network)."""
    return math.ceil(count / 254)


def gcs_links(layout: str, count: int, port: int) -> list[str]:
    """The ``gcs run`` options that reach ``count`` vehicles in ``layout``: ``port`` is the fleet's
    --base-port (per-vehicle) or --shared-port (shared); several networks as ``--network``."""
    networks = network_count(count)
    if layout == "shared":
        groups = [[f"udpout:127.0.0.1:{port + k}"] for k in range(networks)]
    else:
        size = math.ceil(count / networks)  # sitl-fleet's FleetConfig.network_size
        urls = [f"udpout:127.0.0.1:{port + i}" for i in range(count)]
        groups = [urls[k * size:(k + 1) * size] for k in range(networks)]
    if networks == 1:
        return ["--connect", *groups[0]]
    return [arg for k, group in enumerate(groups) for arg in ("--network", f"n{k}={','.join(group)}")]


def fly(layout: str, count: int, *, scenario: Path, workdir: Path, speedup: float | None = 1.0,
        extra_fleet: Sequence[str] = (), extra_gcs: Sequence[str] = (), duration_s: float,
        streams: Sequence[str] = TARGET_STREAMS, startup_cpu_s: float = 0.0, tag: str | None = None) -> pair.PairResult:
    """One flight of ``scenario`` (``count`` vehicles) in ``layout``; ``tag`` names its files in ``workdir``."""
    tag = tag or f"{layout}-{count}"
    shared_port = free_udp_base(network_count(count)) if layout == "shared" else None
    started = pair.start_fleet(workdir, tag, scenario, count, speedup=speedup, streams=streams,
                               fleet_args=[*(() if shared_port is None else ("--shared-port", str(shared_port))),
                                           *extra_fleet])
    links = gcs_links(layout, count, shared_port if shared_port is not None else started.base_port)
    running = pair.start_gcs(workdir, tag, scenario, started, gcs_args=[*links, *extra_gcs])
    try:
        return pair.finish(running, timeout_s=3 * (duration_s + 200.0), gcs_startup_cpu_s=startup_cpu_s)
    finally:
        for process in (running.fleet, running.gcs):
            if process.poll() is None:
                process.kill()
                process.wait()


def holds_real_time(result: pair.PairResult) -> bool:
    """Real-time factor ≥ 0.98, every vehicle fed at ≥ 19 Hz, none lost or released, gcs run exit 0."""
    metrics = result.metrics or {}
    lost = any(e.get("event") == "lost" for e in metrics.get("events", ()))
    return (result.gcs_exit == 0 and result.rtf >= REAL_TIME_FACTOR and result.setpoint_hz is not None
            and result.setpoint_hz >= SETPOINT_HZ and result.fed == result.vehicles and not lost
            and not metrics.get("released"))


def grid_file(workdir: Path, count: int, duration_s: float) -> Path:
    """``gcs scenario grid --count count`` with ``duration_s`` s of formation, written to ``workdir``."""
    path = workdir / f"grid-{count}.toml"
    path.write_text(grid_scenario_toml(count=count, duration_s=duration_s), encoding="utf-8")
    return path


def _cpu(result: pair.PairResult) -> tuple[float, float]:
    per = result.vehicles * result.sim_s
    return result.fleet_cpu_s / per, result.gcs_cpu_s / per


def measure_cost(count: int, duration_s: float, startup_cpu_s: float) -> Table:
    table = Table(f"One link per vehicle against one shared link: {count} vehicles, real time, {duration_s:g} s of "
                  "formation", ["layout", "outcome", "real-time factor", "setpoints/vehicle (lowest)",
                                "fleet CPU-s/vehicle/sim-s", "gcs CPU-s/vehicle/sim-s"])
    costs = {}
    load = load_average()
    with tempfile.TemporaryDirectory(prefix="shared-link-") as tmp:
        scenario = grid_file(Path(tmp), count, duration_s)
        for layout in LAYOUTS:
            result = fly(layout, count, scenario=scenario, workdir=Path(tmp), duration_s=duration_s,
                         startup_cpu_s=startup_cpu_s)
            costs[layout] = _cpu(result)
            problems = result.problems()
            table.rows.append([layout, "FAILED: " + "; ".join(problems) if problems else "flew", f"{result.rtf:.3f}",
                               "—" if result.setpoint_hz is None else f"{result.setpoint_hz:.2f} Hz",
                               f"{costs[layout][0]:.5f}", f"{costs[layout][1]:.5f}"])
            print(f"{layout} {count}: " + " | ".join(table.rows[-1][1:]), file=sys.stderr, flush=True)
    fleet_ratio = costs["shared"][0] / costs["per-vehicle"][0]
    gcs_ratio = costs["shared"][1] / costs["per-vehicle"][1]
    table.notes.append(f"shared / per-vehicle: the fleet's cost {fleet_ratio:.2f}, the ground station's "
                       f"{gcs_ratio:.2f} (target: at most 0.5)")
    table.notes.append(f"load average (1, 5, 15 min) before: {load}; after: {load_average()}; the ground station's "
                       f"start-up imports ({startup_cpu_s:.1f} CPU-s) left out; vehicles stream "
                       f"{', '.join(TARGET_STREAMS)} Hz unasked")
    return table


def measure_largest(counts: Sequence[int], duration_s: float, startup_cpu_s: float) -> Table:
    table = Table(f"The largest fleet that holds real time, {duration_s:g} s of formation",
                  ["layout", "N", "flown as", "holds", "real-time factor", "setpoints/vehicle (lowest)"])
    with tempfile.TemporaryDirectory(prefix="shared-link-") as tmp:
        for layout in LAYOUTS:
            for count in sorted(counts):
                result = fly(layout, count, scenario=grid_file(Path(tmp), count, duration_s), workdir=Path(tmp),
                             duration_s=duration_s, startup_cpu_s=startup_cpu_s)
                held = holds_real_time(result)
                networks = network_count(count)
                table.rows.append([layout, str(count), "one network" if networks == 1 else f"{networks} networks",
                                   "yes" if held else "no: " + "; ".join(result.problems() or ["below real time"]),
                                   f"{result.rtf:.3f}",
                                   "—" if result.setpoint_hz is None else f"{result.setpoint_hz:.2f} Hz"])
                print(f"{layout} {count}: " + " | ".join(table.rows[-1][2:]), file=sys.stderr, flush=True)
                if not held:
                    break  # a larger fleet will not hold either
    table.notes.append(f"holds: real-time factor ≥ {REAL_TIME_FACTOR} over the whole run, every vehicle ≥ "
                       f"{SETPOINT_HZ:g} Hz of setpoints, none lost or released, gcs run exits 0; "
                       f"load average after: {load_average()}")
    return table


def measure_lockstep(duration_s: float, startup_cpu_s: float) -> Table:
    count = load_scenario(LOCKSTEP_SCENARIO).vehicle_count
    table = Table(f"{LOCKSTEP_SCENARIO}, {duration_s:g} s in lock-step",
                  ["layout", "outcome", "wall time", "speed-up", "fleet CPU-s/vehicle/sim-s",
                   "gcs CPU-s/vehicle/sim-s"])
    with tempfile.TemporaryDirectory(prefix="shared-link-") as tmp:
        for layout in LAYOUTS:
            # The packaged scenario by name: sitl-fleet and gcs run both take it so.
            result = fly(layout, count, scenario=Path(LOCKSTEP_SCENARIO), workdir=Path(tmp), speedup=None,
                         extra_fleet=["--lockstep"], extra_gcs=["--duration", f"{duration_s:g}"],
                         duration_s=duration_s, streams=(), startup_cpu_s=startup_cpu_s)
            fleet_cpu, gcs_cpu = _cpu(result)
            problems = result.problems()
            table.rows.append([layout, "FAILED: " + "; ".join(problems) if problems else "flew",
                               f"{result.wall_s:.1f} s", f"{result.sim_s / result.wall_s:.2f}x",
                               f"{fleet_cpu:.5f}", f"{gcs_cpu:.5f}"])
            print(f"lock-step {layout}: " + " | ".join(table.rows[-1][1:]), file=sys.stderr, flush=True)
    table.notes.append(f"load average after: {load_average()}")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--count", type=int, default=250, help="vehicles of the cost table (default 250)")
    parser.add_argument("--counts", type=int, nargs="+", default=[100, 250, 500, 1000],
                        help="fleet sizes tried for the largest that holds real time (default 100 250 500 1000)")
    parser.add_argument("--duration", type=float, default=60.0, help="formation time of the real-time runs, s")
    parser.add_argument("--lockstep-duration", type=float, default=1000.0,
                        help=f"formation time of {LOCKSTEP_SCENARIO} in lock-step, s (default 1000)")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    startup = pair.startup_cpu_s()
    return [measure_cost(args.count, args.duration, startup),
            measure_largest(args.counts, args.duration, startup),
            measure_lockstep(args.lockstep_duration, startup)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
