"""Benchmark: physics + control vehicle-steps per second for N = 1, 10, 100, 1000.

Run ``python -m sitl_sim.bench``. Prints the median of several repeats (shared machines
are noisy; medians are what to compare).
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from sitl_sim.control import Reference
from sitl_sim.sim import QuadrotorFleet, hover_state


def vehicle_steps_per_second(count: int, sim_seconds: float, repeats: int) -> float:
    """Median vehicle-steps/s of ``count`` vehicles flying to a far setpoint."""
    rates = []
    for _ in range(repeats):
        fleet = QuadrotorFleet(hover_state(np.zeros((count, 3))))
        fleet.reference = Reference(pos_m=np.tile([30.0, 20.0, 10.0], (count, 1)))
        steps = round(sim_seconds / fleet.dt_s)
        start = time.perf_counter()
        fleet.step(steps)
        rates.append(count * steps / (time.perf_counter() - start))
    return statistics.median(rates)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl_sim.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sim-seconds", type=float, default=2.0)
    args = parser.parse_args(argv)
    vehicle_steps_per_second(1, 0.01, 1)  # compile (or load the cached kernels) first
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(f"{'N':>6} {'vehicle-steps/s':>16} {'us/step (fleet)':>16}")
    for count in (1, 10, 100, 1000):
        rate = vehicle_steps_per_second(count, args.sim_seconds if count < 1000 else args.sim_seconds / 4,
                                        args.repeats)
        print(f"{count:>6} {rate:>16,.0f} {count / rate * 1e6:>16.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
