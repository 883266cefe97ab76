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

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from gcs.paper.flight_analysis import FlightSummary, summarise
from gcs.scenarios.scenario import Scenario
from gcs.defaults import Model
from gcs.study.runner import Job, Runner, SerialRunner
from gcs.study.variants import DEFAULT_SEED, DEFAULT_SWARM_DURATION_S, jittered_swarm, with_field, with_target_speed

K4_GRID: tuple[float, ...] = (0.01, 0.05, 0.1, 0.2, 0.5, 1.2)  # N; 1.2 N = the continuous reading's value
TARGET_SPEED_GRID_MPS: tuple[float, ...] = (0.18, 0.36, 0.72, 1.44)
FLEET_SIZE_GRID: tuple[int, ...] = (3, 7, 15, 30)
DEFAULT_SWEEP_MODEL: Model = "point-mass"


@dataclass(frozen=True, kw_only=True)
class SweepPoint:
    """One run of a sweep: the grid value, the scenario flown and what it did."""

    value: float
    scenario: Scenario
    summary: FlightSummary
    wall_time_s: float


def run_sweep(variants: Sequence[tuple[float, Scenario]], *, model: Model = DEFAULT_SWEEP_MODEL,
              duration_s: float | None = None, runner: Runner | None = None,
              on_run: Callable[[Scenario], None] | None = None) -> list[SweepPoint]:
    """Fly each (grid value, scenario) offline with ``model`` for ``duration_s`` (default: each scenario's),
    on ``runner`` (:mod:`gcs.study.runner`; default: one after another in this process).

    ``on_run(scenario)`` is called as each flight lands (progress reporting); the points come back in
    the order of ``variants``.
    """
    jobs = [Job(key=str(k), scenario=scenario, model=model, duration_s=duration_s)
            for k, (_, scenario) in enumerate(variants)]
    points: dict[int, SweepPoint] = {}
    for flown in (runner or SerialRunner()).fly(jobs):
        k = int(flown.key)
        value, scenario = variants[k]
        if on_run is not None:
            on_run(scenario)
        points[k] = SweepPoint(value=value, scenario=scenario, summary=summarise(flown.metrics),
                               wall_time_s=flown.wall_time_s)
    return [points[k] for k in range(len(variants))]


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
