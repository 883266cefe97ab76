"""Formation law: one tick of eq. (13)/(24) for N = 10 ... 5000, with and without the KD-tree.

``python -m benchmarks.formation``. The fleet is the generated grid scenario (28 m spacing,
so every member has its grid neighbours in N^α), flying in its plane, one obstacle.
"Dense" finds the neighbour pairs from all N(N−1)/2 distances, "KD-tree" with
scipy's cKDTree; ``gcs.formation.law`` picks the KD-tree from ``KDTREE_MIN_VEHICLES`` on.
"""
from __future__ import annotations

import argparse
import math
import timeit
from collections.abc import Sequence

import numpy as np

import gcs.formation.law as formation
from benchmarks.common import Table, run_cli
from gcs.scenarios.grid import grid_scenario

COUNTS = (10, 100, 1000, 5000)
DENSE_LIMIT = 1000  # beyond this the dense path takes seconds per repeat


def tick_seconds(count: int, *, use_kdtree: bool, repeats: int) -> float:
    """Median time of one :func:`gcs.formation.law.formation_forces` call for ``count`` vehicles."""
    scenario = grid_scenario(count=count)
    pos = np.array(scenario.initial_positions_m, float)
    pos[:, 2] = scenario.z_d_m
    vel = np.zeros_like(pos)
    active = np.ones(count, bool)
    obstacle = pos.mean(axis=0, keepdims=True) + [7.0, 3.0, 0.0]
    saved = formation.KDTREE_MIN_VEHICLES
    formation.KDTREE_MIN_VEHICLES = 0 if use_kdtree else 10 ** 9
    try:
        def tick() -> None:
            formation.formation_forces(pos, vel, leader=scenario.leader, active=active,
                                       target_pos_m=pos[scenario.leader] + 50.0, target_vel_mps=np.zeros(3),
                                       obstacle_pos_m=obstacle, obstacle_vel_mps=np.zeros((1, 3)),
                                       params=scenario.field, planar=True)
        tick()
        number = max(1, 2000 // count)
        return float(np.median(timeit.repeat(tick, number=number, repeat=repeats))) / number
    finally:
        formation.KDTREE_MIN_VEHICLES = saved


def measure(repeats: int = 7) -> Table:
    table = Table("Formation law, one tick (eq. 13/24, all N vehicles)",
                  ["N", "dense pairs", "KD-tree", "default path", "per vehicle"])
    trees = {}
    for count in COUNTS:
        tree = trees[count] = tick_seconds(count, use_kdtree=True, repeats=repeats)
        dense = tick_seconds(count, use_kdtree=False, repeats=repeats) if count <= DENSE_LIMIT else math.nan
        default = tree if count >= formation.KDTREE_MIN_VEHICLES else dense
        table.rows.append([str(count), "—" if math.isnan(dense) else f"{dense * 1e3:.3f} ms", f"{tree * 1e3:.3f} ms",
                           "KD-tree" if count >= formation.KDTREE_MIN_VEHICLES else "dense",
                           f"{default / count * 1e6:.2f} µs"])
    small, large = COUNTS[-2], COUNTS[-1]
    n_log_n = large * math.log(large) / (small * math.log(small))
    table.notes.append(f"median of {repeats} repeats; the default path switches to the KD-tree at "
                       f"{formation.KDTREE_MIN_VEHICLES} vehicles")
    table.notes.append(f"KD-tree tick from {small} to {large} vehicles: ×{trees[large] / trees[small]:.1f} "
                       f"(N log N: ×{n_log_n:.1f})")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--repeats", type=int, default=7)


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.repeats)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
