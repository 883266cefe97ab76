"""Speed-up over MAVLink: ``paper-seven-continuous`` (1000 s) with sitl-fleet + gcs run on loopback.

``python -m benchmarks.speedup [--speedups 40 20 10]``. Flies the scenario once per speed-up,
the first being the one to time, the last the reference: the same vehicle-time formation
should come out whatever the speed-up, so the report gives the wall time of each run and
how far the first run's positions (the metrics' 1 s trajectory samples) are from the
reference's, with the paper's metrics of both.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from benchmarks import pair
from benchmarks.common import Table, run_cli
from benchmarks.fleet_scale import TARGET_STREAMS
from gcs.scenario import SCENARIO_PACKAGE, load_scenario

SCENARIO = "paper-seven-continuous"
METRICS = (("leader_target_distance_final_m", "leader-target end (m)"), ("min_pair_distance_m", "closest pair (m)"),
           ("min_obstacle_distance_m", "closest obstacle (m)"), ("formation_settled_time_s", "settled at (s)"))


def trajectory_gap_m(a: dict, b: dict) -> float:
    """Largest distance between the positions of two runs' trajectories at their common sample times."""
    pos_a = {round(e["t_s"], 3): np.array(e["pos_m"]) for e in a["trajectory"]}
    pos_b = {round(e["t_s"], 3): np.array(e["pos_m"]) for e in b["trajectory"]}
    common = sorted(set(pos_a) & set(pos_b))
    return max(float(np.linalg.norm(pos_a[t] - pos_b[t], axis=1).max()) for t in common)


def fly(scenario: str, speedup: float, autopilot: str) -> pair.PairResult:
    count = load_scenario(scenario).vehicle_count
    with resources.as_file(resources.files(SCENARIO_PACKAGE) / f"{scenario}.toml") as path, \
            tempfile.TemporaryDirectory(prefix="speedup-") as tmp:
        running = pair.start(Path(tmp), f"x{speedup:g}", Path(path), count, speedup=speedup, autopilot=autopilot,
                             streams=TARGET_STREAMS)
        return pair.finish(running, timeout_s=3 * 1200.0 / speedup + 120.0)


def measure(speedups: Sequence[float] = (40.0, 20.0, 10.0), scenario: str = SCENARIO,
            autopilot: str = "px4") -> Table:
    table = Table(f"Speed-up over MAVLink: {scenario}, sitl-fleet + gcs run ({autopilot}) on loopback",
                  ["speed-up", "gcs run wall time", "formation (vehicle time)", "fleet real-time factor",
                   *(label for _, label in METRICS), "max position gap to reference"])
    load = os.getloadavg()[0]
    runs = [fly(scenario, s, autopilot) for s in speedups]
    reference = runs[-1].metrics
    for speedup, run in zip(speedups, runs):
        m = run.metrics or {}
        gap = trajectory_gap_m(m, reference) if m and reference and run is not runs[-1] else math.nan
        table.rows.append([f"{speedup:g}×", f"{run.gcs_wall_s:.1f} s", f"{m.get('sim_time_s', math.nan):.0f} s",
                           f"{run.rtf:.3f}",
                           *("—" if m.get(key) is None else f"{m[key]:.2f}" for key, _ in METRICS),
                           "reference" if run is runs[-1] else f"{gap:.2f} m"])
        if run.gcs_exit != 0:
            table.notes.append(f"{speedup:g}×: gcs run exited {run.gcs_exit}: …{run.gcs_tail}")
    table.notes.append("wall time of the whole gcs run: connect, take-off, 1000 s of formation, landing; the "
                       "real-time factor is the fleet's, relative to its speed-up")
    table.notes.append(f"vehicles stream {', '.join(TARGET_STREAMS)} Hz unasked, as in the fleet-scale runs")
    table.notes.append(f"load average at the start: {load:.1f} on {os.cpu_count()} cores")
    return table


def main(argv: Sequence[str] | None = None) -> int:
    def arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--speedups", type=float, nargs="+", default=[40.0, 20.0, 10.0],
                            help="first: the run to time; last: the reference (default 40 20 10)")
        parser.add_argument("--scenario", default=SCENARIO)
        parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    return run_cli(__doc__.splitlines()[0], arguments, lambda a: [measure(a.speedups, a.scenario, a.autopilot)], argv)


if __name__ == "__main__":
    raise SystemExit(main())
