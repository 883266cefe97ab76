"""Scenario variants for studies and sweeps, built from a loaded scenario without touching a file.

Each variant is a :class:`~gcs.scenarios.scenario.Scenario` made with :func:`dataclasses.replace`
(or, for a swarm of any size, from a generated table through the scenario parser), so a
variant is checked exactly as a scenario file would be.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from gcs.formation.targets import ConstantVelocityTarget
from gcs.scenarios.scenario import Scenario, parse_scenario

DEFAULT_SEED = 1
# Jittered grid: members start beyond r^α of each other (40 − 2·4 = 32 m > 30 m), as in the
# paper's seven-robot case, where "at initial time t = 0 there are no communications".
DEFAULT_GRID_SPACING_M = 40.0
DEFAULT_GRID_JITTER_M = 4.0
DEFAULT_SWARM_DURATION_S = 1000.0
# Paper seven-robot geometry, relative to the leader: target (120, 200) away, obstacle (100, 100).
_PAPER_TARGET_OFFSET_M = np.array([120.0, 200.0])
_PAPER_OBSTACLE_OFFSET_M = np.array([100.0, 100.0])
_PAPER_TARGET_VEL_MPS = (0.3, -0.2, 0.0)


class VariantError(ValueError):
    """A variant cannot be built (a bad value, or a scenario without what the change needs); one line."""


def with_field(scenario: Scenario, *, name: str, **changes: Any) -> Scenario:
    """``scenario`` with some :class:`~gcs.formation.potential.FieldParams` attributes changed, renamed ``name``."""
    return replace(scenario, name=name, field=replace(scenario.field, **changes))


def with_target_speed(scenario: Scenario, speed_mps: float, *, name: str) -> Scenario:
    """``scenario`` with its constant-velocity target at ``speed_mps`` along the same direction.

    Raises:
        VariantError: the target does not move at a constant velocity, or the speed is not positive.
    """
    target = scenario.target
    if not isinstance(target, ConstantVelocityTarget):
        raise VariantError(f"{scenario.name}: the target speed sweep needs a constant-velocity target")
    if not (math.isfinite(speed_mps) and speed_mps > 0):
        raise VariantError(f"target speed must be a positive number, got {speed_mps!r}")
    vel = np.asarray(target.vel_mps, dtype=float)
    new = ConstantVelocityTarget(pos0_m=np.asarray(target.pos0_m), vel_mps=vel / np.linalg.norm(vel) * speed_mps)
    return replace(scenario, name=name, target=new)


def jittered_swarm(count: int, *, seed: int = DEFAULT_SEED, far_field: str = "continuous",
                   spacing_m: float = DEFAULT_GRID_SPACING_M, jitter_m: float = DEFAULT_GRID_JITTER_M,
                   duration_s: float = DEFAULT_SWARM_DURATION_S) -> Scenario:
    """``count`` vehicles on a square grid ``spacing_m`` apart, each moved by a seeded uniform
    jitter of up to ``jitter_m`` in x and y; the leader is the vehicle nearest the centre.

    The paper's seven-robot geometry scaled to the grid: the target starts (120, 200) m from
    the leader plus the grid's half-diagonal along that direction and moves at (0.3, −0.2) m/s;
    one obstacle stands (100, 100) m from the leader, also pushed out by the half-diagonal.
    Planar at z_d = 10 m; Table I except the ``far_field`` reading of eq. (23).

    Raises:
        VariantError: fewer than 2 vehicles, or a jitter that lets two start within r0^α's half.
    """
    if count < 2:
        raise VariantError(f"a swarm needs at least 2 vehicles, got {count}")
    if not 0 <= jitter_m < spacing_m / 4:
        raise VariantError(f"jitter must be within [0, spacing/4), got {jitter_m!r}")
    cols = math.ceil(math.sqrt(count))
    grid = np.array([(spacing_m * (k % cols), spacing_m * (k // cols)) for k in range(count)], dtype=float)
    rng = np.random.default_rng(seed)
    points = grid + rng.uniform(-jitter_m, jitter_m, size=grid.shape)
    centre = grid.mean(axis=0)
    leader = int(np.argmin(np.linalg.norm(points - centre, axis=1)))
    half_diagonal = float(np.linalg.norm(grid.max(axis=0) - grid.min(axis=0))) / 2.0
    lead = points[leader]

    def pushed(offset: np.ndarray) -> list[float]:
        out = lead + offset * (1.0 + half_diagonal / float(np.linalg.norm(offset)))
        return [float(out[0]), float(out[1]), 10.0]

    data = {
        "description": f"{count} vehicles on a jittered grid (seed {seed}), paper-seven geometry, "
                       f"{far_field} far field",
        "duration_s": duration_s, "z_d_m": 10.0, "planar": True, "leader": leader,
        "initial_positions_m": [[float(x), float(y)] for x, y in points],
        "field": {"far_field": far_field},
        "target": {"kind": "constant-velocity", "pos_m": pushed(_PAPER_TARGET_OFFSET_M),
                   "vel_mps": list(_PAPER_TARGET_VEL_MPS)},
        "obstacles": [{"pos_m": pushed(_PAPER_OBSTACLE_OFFSET_M)}],
    }
    name = f"swarm-{count}-{far_field}"
    return parse_scenario(data, name=name, source=name)
