"""Physics + control throughput: vehicle-steps per second of the compiled fleet, N = 1 ... 1000.

``python -m benchmarks.physics``. Each figure is the median of several repeats of
:meth:`sitl_sim.sim.QuadrotorFleet.step` with every vehicle flying to a far setpoint (the
controller and the rotor saturation both at work), at the default 400 Hz.
"""
from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np

from benchmarks.common import Table, median_of, run_cli
from sitl_sim.control import Reference
from sitl_sim.sim import QuadrotorFleet, hover_state

COUNTS = (1, 10, 100, 1000)


def vehicle_steps_per_second(count: int, sim_seconds: float, repeats: int) -> float:
    """Median vehicle-steps/s of ``count`` vehicles flying ``sim_seconds`` to a far setpoint."""
    def once() -> float:
        fleet = QuadrotorFleet(hover_state(np.zeros((count, 3))))
        fleet.reference = Reference(pos_m=np.tile([30.0, 20.0, 10.0], (count, 1)))
        steps = round(sim_seconds / fleet.dt_s)
        start = time.perf_counter()
        fleet.step(steps)
        return count * steps / (time.perf_counter() - start)
    return median_of(repeats, once)


def measure(repeats: int = 5, sim_seconds: float = 2.0) -> Table:
    vehicle_steps_per_second(1, 0.01, 1)  # compile (or load the cached kernels) first
    table = Table("Physics + control (RK4 model and backstepping at 400 Hz)",
                  ["N", "vehicle-steps/s", "µs per vehicle-step", "real-time vehicles per core"])
    for count in COUNTS:
        rate = vehicle_steps_per_second(count, sim_seconds if count < 1000 else sim_seconds / 4, repeats)
        table.rows.append([str(count), f"{rate:,.0f}", f"{1e6 / rate:.2f}", f"{rate / 400:,.0f}"])
    table.notes.append(f"median of {repeats} runs of {sim_seconds:g} s of sim time "
                       f"({sim_seconds / 4:g} s at N = 1000)")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sim-seconds", type=float, default=2.0)


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.repeats, args.sim_seconds)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
