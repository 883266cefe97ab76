"""Offline: ``gcs simulate paper-seven-continuous`` (1000 s, full quadrotor dynamics), time and accuracy.

``python -m benchmarks.offline``. Times the whole command (a fresh process, imports and
compiled-kernel loading included) and the simulation loop alone, and compares the run at the
default 400 Hz physics with one at ``--physics-hz 1000`` (a 1 ms step): the largest distance
between the two runs' vehicle positions at the metrics' 1 s trajectory samples.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence

from benchmarks.common import Table, run_cli
from benchmarks.speedup import trajectory_gap_m
from gcs.scenarios.scenario import load_scenario
from gcs.offline.simulate import simulate
from sitl_sim.defaults import DEFAULT_PHYSICS_HZ

SCENARIO = "paper-seven-continuous"


def command_wall_s(scenario: str) -> float:
    """Wall time of one ``gcs simulate`` process, start to exit."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "gcs", "simulate", scenario], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def measure(repeats: int = 3, scenario: str = SCENARIO) -> Table:
    table = Table(f"Offline: gcs simulate {scenario} (quadrotor model, 20 Hz formation)",
                  ["physics", "gcs simulate, whole command", "simulation loop", "sim time",
                   "max position gap to the 1 ms step"])
    loaded = load_scenario(scenario)
    simulate(loaded, duration_s=1.0)  # load the compiled kernels once
    runs = {}
    for hz in (DEFAULT_PHYSICS_HZ, 1000.0):
        results = [simulate(loaded, physics_hz=hz) for _ in range(repeats)]
        runs[hz] = statistics.median(r.wall_time_s for r in results), results[0].metrics
    command = statistics.median(command_wall_s(scenario) for _ in range(repeats))
    fine = runs[1000.0][1]
    for hz, (loop, metrics) in runs.items():
        table.rows.append([f"{hz:g} Hz" + (" (default)" if hz == DEFAULT_PHYSICS_HZ else ""),
                           f"{command:.2f} s" if hz == DEFAULT_PHYSICS_HZ else "—", f"{loop:.2f} s",
                           f"{metrics['sim_time_s']:.0f} s",
                           "reference" if hz == 1000.0 else f"{trajectory_gap_m(metrics, fine) * 100:.2f} cm"])
    table.notes.append(f"median of {repeats} runs; the command includes start-up (imports, loading the compiled "
                       "kernels); trajectories compared at every 1 s sample of every vehicle (positions kept to 1 mm)")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default=SCENARIO)


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.repeats, args.scenario)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
