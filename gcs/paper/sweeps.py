"""Sensitivity sweeps of the paper reproduction: small, seeded grids of scenario variants flown offline.

Three grids (``gcs reproduce`` tabulates them in ``docs/paper-reproduction.md``):

* k_i^l4, the far-field member-leader constant of eq. (23) as printed, on the 3- and 7-robot swarms;
* the target speed, along the paper's direction (0.3, −0.2)/|·|, on both swarms (continuous reading);
* the fleet size, leader plus members on a seeded jittered grid (:func:`jittered_swarm`).

Variants are built from a loaded :class:`~gcs.scenarios.scenario.Scenario` with :func:`dataclasses.replace`,
so nothing on disk changes. The default model is the point mass (1): the formation law is
the same, and the reproduction reports how far the full quadrotor runs differ from it.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gcs.paper.flight_analysis import FlightSummary, summarise
from gcs.scenarios.scenario import Scenario, parse_scenario
from gcs.defaults import Model
from gcs.offline.simulate import simulate
from gcs.formation.targets import ConstantVelocityTarget

K4_GRID: tuple[float, ...] = (0.01, 0.05, 0.1, 0.2, 0.5, 1.2)  # N; 1.2 N = the continuous reading's value
TARGET_SPEED_GRID_MPS: tuple[float, ...] = (0.18, 0.36, 0.72, 1.44)
FLEET_SIZE_GRID: tuple[int, ...] = (3, 7, 15, 30)
DEFAULT_SWEEP_MODEL: Model = "point-mass"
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


class SweepError(ValueError):
    """A sweep cannot be built (bad grid value or a scenario without the needed target)."""


def with_field(scenario: Scenario, *, name: str, **changes: Any) -> Scenario:
    """``scenario`` with some :class:`~gcs.formation.potential.FieldParams` attributes changed, renamed ``name``."""
    return replace(scenario, name=name, field=replace(scenario.field, **changes))


def with_target_speed(scenario: Scenario, speed_mps: float, *, name: str) -> Scenario:
    """``scenario`` with its constant-velocity target at ``speed_mps`` along the same direction.

    Raises:
        SweepError: the target does not move at a constant velocity, or the speed is not positive.
    """
    target = scenario.target
    if not isinstance(target, ConstantVelocityTarget):
        raise SweepError(f"{scenario.name}: the target speed sweep needs a constant-velocity target")
    if not (math.isfinite(speed_mps) and speed_mps > 0):
        raise SweepError(f"target speed must be a positive number, got {speed_mps!r}")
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
        SweepError: fewer than 2 vehicles, or a jitter that lets two start within r0^α's half.
    """
    if count < 2:
        raise SweepError(f"a swarm needs at least 2 vehicles, got {count}")
    if not 0 <= jitter_m < spacing_m / 4:
        raise SweepError(f"jitter must be within [0, spacing/4), got {jitter_m!r}")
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


@dataclass(frozen=True, kw_only=True)
class SweepPoint:
    """One run of a sweep: the grid value, the scenario flown and what it did."""

    value: float
    scenario: Scenario
    summary: FlightSummary
    wall_time_s: float


def run_sweep(variants: Sequence[tuple[float, Scenario]], *, model: Model = DEFAULT_SWEEP_MODEL,
              duration_s: float | None = None,
              on_run: Callable[[Scenario], None] | None = None) -> list[SweepPoint]:
    """Fly each (grid value, scenario) offline with ``model`` for ``duration_s`` (default: each scenario's).

    ``on_run(scenario)`` is called before each run (progress reporting).
    """
    points = []
    for value, scenario in variants:
        if on_run is not None:
            on_run(scenario)
        result = simulate(scenario, duration_s=duration_s, model=model)
        points.append(SweepPoint(value=value, scenario=scenario, summary=summarise(result.metrics),
                                 wall_time_s=result.wall_time_s))
    return points


def k4_variants(base: Scenario, grid: Sequence[float] = K4_GRID) -> list[tuple[float, Scenario]]:
    """``base`` with eq. (23) as printed and k_i^l4 = each grid value (N)."""
    return [(k4, with_field(base, name=f"{base.name}-k4-{k4:g}", far_field="printed", k4=k4)) for k4 in grid]


def speed_variants(base: Scenario, grid: Sequence[float] = TARGET_SPEED_GRID_MPS) -> list[tuple[float, Scenario]]:
    """``base`` with its target at each grid speed (m/s), same direction."""
    return [(v, with_target_speed(base, v, name=f"{base.name}-v{v:g}")) for v in grid]


def fleet_size_variants(grid: Sequence[int] = FLEET_SIZE_GRID, *, far_field: str = "continuous",
                        seed: int = DEFAULT_SEED,
                        duration_s: float = DEFAULT_SWARM_DURATION_S) -> list[tuple[float, Scenario]]:
    """:func:`jittered_swarm` of each grid size."""
    return [(float(n), jittered_swarm(n, seed=seed, far_field=far_field, duration_s=duration_s)) for n in grid]
