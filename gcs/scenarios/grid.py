"""Generated scenarios: a grid of N vehicles, for fleets too large to list by hand (``gcs scenario grid``)."""
from __future__ import annotations

import math
import tomllib

import numpy as np

from gcs.defaults import DEFAULT_GRID_DURATION_S, DEFAULT_GRID_SPACING_M, DEFAULT_GRID_TARGET_SPEED_MPS
from gcs.scenarios.scenario import Scenario, ScenarioError, parse_scenario


def grid_scenario_toml(*, count: int, spacing_m: float = DEFAULT_GRID_SPACING_M,
                       duration_s: float = DEFAULT_GRID_DURATION_S, z_d_m: float = 10.0,
                       target_speed_mps: float = DEFAULT_GRID_TARGET_SPEED_MPS) -> str:
    """A scenario file (TOML text) with ``count`` vehicles on a square grid, ``spacing_m`` apart.

    The leader is the vehicle nearest the grid's centre; the target starts 50 m north-east of
    it at z_d and moves north-east at ``target_speed_mps``. No obstacles; planar flight at
    ``z_d_m``; eq. (23) with the continuous far field, so members at any distance keep their
    pull towards the leader. The default 28 m spacing lies between r0^α (20 m) and r^α
    (30 m): grid neighbours are in each other's N^α from the start, so the springs hold the
    grid together while it follows the leader, and the leader's pull does not squeeze a pair
    below the 10 m safety distance within a minute.

    Raises:
        ScenarioError: a count below 1 or a non-positive spacing, duration or speed.
    """
    if count < 1:
        raise ScenarioError(f"grid: --count must be at least 1, got {count}")
    for name, value in (("spacing", spacing_m), ("duration", duration_s), ("target speed", target_speed_mps)):
        if not (math.isfinite(value) and value > 0):
            raise ScenarioError(f"grid: {name} must be a positive number, got {value!r}")
    cols = math.ceil(math.sqrt(count))
    points = [(spacing_m * (i % cols), spacing_m * (i // cols)) for i in range(count)]
    centre = np.mean(points, axis=0)
    leader = int(np.argmin([math.dist(p, centre) for p in points]))
    lx, ly = points[leader]
    heading = target_speed_mps / math.sqrt(2.0)
    rows = ",\n".join(f"    [{x:g}, {y:g}]" for x, y in points)
    return f"""\
# Generated: {count} vehicles on a {cols}-column grid, {spacing_m:g} m apart (gcs scenario grid).
description = "{count}-vehicle grid, {spacing_m:g} m spacing, leader {leader} follows a target moving north-east"
duration_s = {duration_s:g}
z_d_m = {z_d_m:g}
planar = true
leader = {leader}
initial_positions_m = [
{rows},
]

[field]
far_field = "continuous"

[target]
kind = "constant-velocity"
pos_m = [{lx + 50.0:g}, {ly + 50.0:g}, {z_d_m:g}]
vel_mps = [{heading:.6g}, {heading:.6g}, 0.0]
"""


def grid_scenario(*, count: int, spacing_m: float = DEFAULT_GRID_SPACING_M,
                  duration_s: float = DEFAULT_GRID_DURATION_S) -> Scenario:
    """The :func:`grid_scenario_toml` scenario, parsed (named ``grid-<count>``)."""
    text = grid_scenario_toml(count=count, spacing_m=spacing_m, duration_s=duration_s)
    return parse_scenario(tomllib.loads(text), name=f"grid-{count}", source=f"grid-{count}")
