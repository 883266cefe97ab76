"""Reproduce section VI of Dang & Horn and write ``docs/paper-reproduction.md`` (``gcs reproduce``).

One command (``gcs reproduce --out docs/``, :mod:`gcs.cli.reproduce`) flies every
paper scenario offline on the full quadrotor model (:mod:`gcs.offline.simulate`), again as point
masses (to show the sweeps may use them), and over MAVLink loopback: a ``sitl-fleet``
subprocess at a high ``--speedup`` and ``gcs run``'s flight in this process
(:func:`gcs.flight.demo.fly_demo`). It adds the scenario variants that make a failing claim hold,
runs the sensitivity sweeps of :mod:`gcs.paper.sweeps`, checks each run against the paper's
claims, and writes the report with its figures (:mod:`gcs.record.plots`, plus ``gathering.png``
drawn here). Every number in the report is computed by the run that generated it.

Speed-up: the ground station runs on vehicle time but must keep up with the fleet; the
default gives each flight :data:`MAVLINK_SPEEDUP_BUDGET` vehicle-speedups (13x for three
vehicles, 5.7x for seven, at most 20x), which a loaded two-core machine sustains. A flight
whose ground station fell behind (a "not keeping up" warning, a vehicle that left its
external mode or went stale) is flown once more at half the speed-up; the report names the
retry and why, and shows how far each flight ended from the offline one.
"""
from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.defaults import (DEFAULT_MODEL, DEFAULT_OUT_DIR, DEFAULT_RATE_HZ, DOC_NAME, FIGURES_DIR,
                          MAVLINK_SPEEDUP_BUDGET, MAX_MAVLINK_SPEEDUP, MODELS, Model)
from gcs.record import plots
from gcs.paper.flight_analysis import (DEFAULT_HOLD_S, DEFAULT_REACH_M, DEFAULT_STEADY_WINDOW_S, AnalysisError,
                                 FlightSummary, Track, end_difference_m, summarise)
from gcs.record.metrics import DEFAULT_ALTITUDE_CAPTURE_M, DEFAULT_SETTLE_BAND_M
from gcs.formation.potential import DEFAULT_FIELD, FieldParams
from gcs.scenarios.scenario import (DEFAULT_MIN_OBSTACLE_CLEARANCE_M, DEFAULT_SAFETY_DISTANCE_M, Scenario, ScenarioError,
                          load_scenario)
from gcs.offline.simulate import SimulationError, simulate, start_positions_m
from gcs.paper.sweeps import (DEFAULT_GRID_JITTER_M, DEFAULT_GRID_SPACING_M, DEFAULT_SEED, DEFAULT_SWEEP_MODEL,
                        FLEET_SIZE_GRID, K4_GRID, TARGET_SPEED_GRID_MPS, SweepPoint, fleet_size_variants, k4_variants,
                        run_sweep, speed_variants, with_field)

# A time the paper gives counts as reproduced when the run gets there no later than this factor of it.
CLAIM_SLACK = 1.5
# Two event times (e.g. an obstacle pass) "match" within this fraction of the paper's value.
TIMING_TOLERANCE = 0.5
ALTITUDE_TOLERANCE_M = 0.5
MAVLINK_AUTOPILOT = "px4"
LOG_TICKS_M = (1, 2, 5, 10, 15, 20, 30, 50, 100, 200, 300, 500, 1000)


class ReproduceError(RuntimeError):
    """The reproduction cannot run (bad settings, no matplotlib, a scenario missing); one line."""


@dataclass(frozen=True, kw_only=True)
class Group:
    """One of the paper's simulation cases, with what the paper says about it.

    Attributes:
        key: short name.
        title: section title in the report.
        figures: the paper's figure numbers.
        quote: the paper's words about the result (section VI).
        gather_s: "members have found their swarm" by this time, s.
        steady_s: "the organization of the swarm starts set stable" at this time, s.
        settle_s: the formation is stable for good from this time, s.
        obstacle_s: the obstacles are avoided at these times, one per obstacle, s.
        plots: figure files (of :mod:`gcs.record.plots`, or ``gathering.png``) shown for it.
    """

    key: str
    title: str
    figures: str
    quote: str
    gather_s: float | None = None
    steady_s: float | None = None
    settle_s: float | None = None
    obstacle_s: tuple[float, ...] = ()
    plots: tuple[str, ...] = ()


@dataclass(frozen=True, kw_only=True)
class Case:
    """A scenario flown for the report: a paper scenario or a variant of one.

    Attributes:
        scenario: packaged scenario name.
        group: :attr:`Group.key`.
        label: how tables name it (the eq. (23) reading or the change).
        variant_of: the paper scenario it changes (None: it is a paper scenario).
        mavlink: also fly it over MAVLink loopback.
    """

    scenario: str
    group: str
    label: str
    variant_of: str | None = None
    mavlink: bool = True


GROUPS: tuple[Group, ...] = (
    Group(key="case1", title="Case 1: static target", figures="Fig. 8",
          quote="while reaching to the position of the target the altitude of the leader is always kept stable "
                "by the controller (36)",
          plots=("trajectory_3d.png", "altitude.png")),
    Group(key="case2", title="Case 2: moving target", figures="Fig. 9",
          quote="The trajectory of the leader is always to reach the trajectory of the target",
          plots=("top_down.png", "leader_target.png")),
    Group(key="three", title="Three robots, two obstacles", figures="Figs. 10 and 11",
          quote="At t=100s and t=150s the swarm avoided obstacles effectively, but the formation is broken while "
                "avoiding these obstacles (distances between robots in the swarm always changes from t=0 to "
                "t=600s [...]). Since time t=600s the stability of the swarm is set and maintained [...], swarm's "
                "trajectory always reached the target's trajectory.",
          settle_s=600.0, obstacle_s=(100.0, 150.0),
          plots=("top_down.png", "pair_distances.png", "gathering.png")),
    Group(key="seven", title="Seven robots, one obstacle", figures="Fig. 12",
          quote="at initial time t=0 there are no communications between members in swarm, but after time t=100s, "
                "under the effect of the attractive force field of the leader these members have found their swarm "
                "quickly. The organization of the swarm starts set stable at t=200s. Obstacle avoidance is achieved "
                "successfully at t=500s. However, the stability and robustness of swarm is broken while avoiding "
                "this obstacle and then it is reset at t=700s",
          gather_s=100.0, steady_s=200.0, settle_s=700.0, obstacle_s=(500.0,),
          plots=("top_down.png", "pair_distances.png", "gathering.png")),
)

# The variants' k4 is the smallest of sweeps.K4_GRID that makes every check hold (the report
# recomputes that smallest value from the sweep and says whether it still agrees).
CASES: tuple[Case, ...] = (
    Case(scenario="paper-case1", group="case1", label="Table I"),
    Case(scenario="paper-case2", group="case2", label="Table I"),
    Case(scenario="paper-three", group="three", label="as printed"),
    Case(scenario="paper-three-continuous", group="three", label="continuous"),
    Case(scenario="paper-three-k4-0.1", group="three", label="printed, k4 = 0.1 N", variant_of="paper-three",
         mavlink=False),
    Case(scenario="paper-seven", group="seven", label="as printed"),
    Case(scenario="paper-seven-continuous", group="seven", label="continuous"),
    Case(scenario="paper-seven-k4-0.5", group="seven", label="printed, k4 = 0.5 N", variant_of="paper-seven",
         mavlink=False),
)

SWARM_BASES = {"three": ("paper-three", "paper-three-continuous"), "seven": ("paper-seven", "paper-seven-continuous")}


def group_of(key: str) -> Group:
    """The :class:`Group` named ``key``."""
    return next(g for g in GROUPS if g.key == key)


@dataclass(frozen=True, kw_only=True)
class ReproduceConfig:
    """What to run and where to write.

    Attributes:
        out_dir: the report goes to ``out_dir/paper-reproduction.md``, figures under ``out_dir/figures``.
        model: vehicle model of the offline runs of the cases.
        duration_cap_s: fly every case at most this long, s (None: each scenario's duration).
        compare_point_mass: also fly each case as point masses (for the sweeps' justification).
        mavlink: also fly the paper scenarios over MAVLink loopback.
        mavlink_duration_s: formation time of the MAVLink flights, s (None: as offline).
        speedup: sitl-fleet speed-up (None: :func:`mavlink_speedup` of the fleet size).
        sweeps: run the sensitivity sweeps.
        sweep_model: vehicle model of the sweeps.
        sweep_duration_s: formation time of each sweep run, s (None: each scenario's).
        figures: draw the figures.
        command: the command line, quoted in the report.
    """

    out_dir: Path = DEFAULT_OUT_DIR
    model: Model = DEFAULT_MODEL
    duration_cap_s: float | None = None
    compare_point_mass: bool = True
    mavlink: bool = True
    mavlink_duration_s: float | None = None
    speedup: float | None = None
    sweeps: bool = True
    sweep_model: Model = DEFAULT_SWEEP_MODEL
    sweep_duration_s: float | None = None
    figures: bool = True
    command: str = "gcs reproduce --out docs/"

    def __post_init__(self) -> None:
        for name in ("duration_cap_s", "mavlink_duration_s", "speedup", "sweep_duration_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ReproduceError(f"{name} must be a positive number, got {value!r}")
        for name in ("model", "sweep_model"):
            if getattr(self, name) not in MODELS:
                raise ReproduceError(f"{name} must be one of {', '.join(MODELS)}, got {getattr(self, name)!r}")


def mavlink_speedup(vehicles: int) -> float:
    """The default sitl-fleet speed-up for a fleet: the budget shared by its vehicles, 1..50."""
    return min(MAX_MAVLINK_SPEEDUP, max(1.0, MAVLINK_SPEEDUP_BUDGET / vehicles))


@dataclass(frozen=True, kw_only=True)
class Check:
    """One property of a run: its name, whether it holds, and the numbers behind it."""

    name: str
    passed: bool
    detail: str


@dataclass(kw_only=True)
class MavlinkRun:
    """A MAVLink loopback flight: its metrics (None if it never flew), or the error that ended it."""

    metrics: dict[str, Any] | None
    error: str | None
    speedup: float
    duration_s: float
    wall_time_s: float
    gap_warnings: int = 0
    longest_gap_s: float = 0.0
    summary: FlightSummary | None = None
    checks: list[Check] = field(default_factory=list)
    end_difference_m: float | None = None
    retried: str | None = None  # why an earlier, faster attempt was discarded

    @property
    def trouble(self) -> str | None:
        """Why this flight is not a faithful run of the formation (None: it is)."""
        reasons = []
        if self.error:
            reasons.append(self.error)
        if self.gap_warnings:
            reasons.append(f"{self.gap_warnings} ground-station lag warnings (gaps up to {self.longest_gap_s:.2f} s)")
        if self.metrics is not None:
            released = self.metrics.get("released") or {}
            reasons += [f"{name} released: {why}" for name, why in released.items()]
            stale = sum(1 for e in self.metrics.get("trajectory", []) if not all(e.get("active", [True])))
            if stale:
                reasons.append(f"{stale} trajectory samples with an inactive vehicle")
        return "; ".join(reasons) or None


@dataclass(kw_only=True)
class CaseRun:
    """Everything flown for one :class:`Case`."""

    case: Case
    scenario: Scenario
    metrics: dict[str, Any]
    summary: FlightSummary
    checks: list[Check]
    wall_time_s: float
    point_mass: FlightSummary | None = None
    point_mass_difference_m: float | None = None
    mavlink: MavlinkRun | None = None
    figures: dict[str, Path] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


@dataclass(kw_only=True)
class Sweeps:
    """The sweep results, by name (lists of :class:`~gcs.paper.sweeps.SweepPoint`)."""

    k4: dict[str, list[SweepPoint]] = field(default_factory=dict)
    far_field: dict[str, list[SweepPoint]] = field(default_factory=dict)
    speed: dict[str, list[SweepPoint]] = field(default_factory=dict)
    fleet_size: dict[str, list[SweepPoint]] = field(default_factory=dict)
    wall_time_s: float = 0.0


@dataclass(kw_only=True)
class Reproduction:
    """The whole reproduction: every case, the sweeps, timings."""

    config: ReproduceConfig
    runs: list[CaseRun]
    sweeps: Sweeps | None
    offline_wall_s: float = 0.0
    mavlink_wall_s: float = 0.0
    total_wall_s: float = 0.0

    def run(self, scenario: str) -> CaseRun | None:
        return next((r for r in self.runs if r.case.scenario == scenario), None)


def check_run(case: Case, scenario: Scenario, summary: FlightSummary) -> list[Check]:
    """The paper's headline properties for one run of ``case``.

    Every run: the leader ends within ``DEFAULT_REACH_M`` of the target, and no vehicle is
    more than ``ALTITUDE_TOLERANCE_M`` off z_d once there (nor ever above it by more).
    Swarms: no pair closer than the safety distance, the fleet gathered at the end, and
    the formation settled (and gathered) no later than ``CLAIM_SLACK`` × the paper's time.
    With obstacles: none closer than the clearance.
    """
    group = group_of(case.group)
    checks = []
    n = scenario.vehicle_count
    if n > 1:
        ok = summary.min_pair_m is not None and summary.min_pair_m >= scenario.safety_distance_m
        checks.append(Check(name="safety", passed=ok,
                            detail=f"closest pair {_m(summary.min_pair_m)} m vs {scenario.safety_distance_m:g} m"))
    if scenario.obstacles.count:
        ok = summary.min_obstacle_m is not None and summary.min_obstacle_m >= scenario.min_obstacle_clearance_m
        checks.append(Check(name="clearance", passed=ok,
                            detail=f"closest obstacle {_m(summary.min_obstacle_m)} m vs "
                                   f"{scenario.min_obstacle_clearance_m:g} m"))
    final = summary.leader_target_final_m
    checks.append(Check(name="reach", passed=final is not None and final <= DEFAULT_REACH_M,
                        detail=f"leader {_m(final)} m from the target at the end (≤ {DEFAULT_REACH_M:g} m)"))
    alt = summary.max_altitude_error_m
    ok = alt is not None and alt <= ALTITUDE_TOLERANCE_M and summary.max_overshoot_m <= ALTITUDE_TOLERANCE_M
    checks.append(Check(name="altitude", passed=ok,
                        detail=f"altitude error {_m(alt)} m after reaching z_d, overshoot "
                               f"{_m(max(summary.max_overshoot_m, 0.0))} m (≤ {ALTITUDE_TOLERANCE_M:g} m)"))
    if n > 1:
        ok = summary.gathered_from_s is not None
        checks.append(Check(name="joined", passed=ok,
                            detail="every member linked to the leader within r^α at the end" if ok
                            else "a member is not linked to the leader at the end"))
    if group.gather_s is not None:
        ok = summary.gathered_s is not None and summary.gathered_s <= CLAIM_SLACK * group.gather_s
        checks.append(Check(name="gather", passed=ok,
                            detail=f"gathered at {_s(summary.gathered_s)} (paper ~{group.gather_s:g} s)"))
    if group.settle_s is not None:
        ok = summary.settled_s is not None and summary.settled_s <= CLAIM_SLACK * group.settle_s
        checks.append(Check(name="settle", passed=ok,
                            detail=f"settled at {_s(summary.settled_s)} (paper ~{group.settle_s:g} s)"))
    return checks


class _SetpointGapWatch(logging.Handler):
    """Counts the ground station's "not keeping up" warnings (:mod:`gcs.flight.vehicles`) during a flight."""

    def __init__(self) -> None:
        super().__init__(level=logging.WARNING)
        self.count = 0
        self.longest_s = 0.0

    def emit(self, record: logging.LogRecord) -> None:
        if "not keeping up" not in record.msg:
            return
        self.count += 1
        args = record.args if isinstance(record.args, tuple) else ()
        if len(args) >= 2 and isinstance(args[1], (int, float)):
            self.longest_s = max(self.longest_s, float(args[1]))


def fly_mavlink(case: Case, scenario: Scenario, *, duration_s: float, speedup: float) -> MavlinkRun:
    """Fly ``case`` over MAVLink loopback against a ``sitl-fleet`` subprocess; never raises for a
    failed flight (the :class:`MavlinkRun` carries the error)."""
    from gcs.flight.demo import fly_demo
    from gcs.flight.run import FlightFailed

    watch = _SetpointGapWatch()
    vehicles_log = logging.getLogger("gcs.flight.vehicles")
    vehicles_log.addHandler(watch)
    wall0 = time.perf_counter()
    metrics: dict[str, Any] | None
    error: str | None = None
    try:
        result = asyncio.run(fly_demo(scenario, case.scenario, speedup=speedup, autopilot=MAVLINK_AUTOPILOT,
                                      duration_s=duration_s, rate_hz=DEFAULT_RATE_HZ))
        metrics = result.metrics
        if result.interrupted:
            error = "interrupted"
    except FlightFailed as exc:
        metrics, error = exc.metrics, str(exc)
    except OSError as exc:
        metrics, error = None, f"cannot fly over MAVLink: {exc.strerror or exc}"
    finally:
        vehicles_log.removeHandler(watch)
    if metrics is None and error is None:
        error = "the formation never started"
    return MavlinkRun(metrics=metrics, error=error, speedup=speedup, duration_s=duration_s,
                      wall_time_s=time.perf_counter() - wall0, gap_warnings=watch.count,
                      longest_gap_s=watch.longest_s)


def _duration(scenario: Scenario, cap_s: float | None) -> float:
    return scenario.duration_s if cap_s is None else min(scenario.duration_s, cap_s)


def run_case(case: Case, config: ReproduceConfig, *, progress: Callable[[str], None]) -> CaseRun:
    """Fly ``case`` offline (and as point masses, and over MAVLink, as ``config`` says) and check it.

    Raises:
        ReproduceError: the scenario cannot be loaded or flown offline.
    """
    try:
        scenario = load_scenario(case.scenario)
        duration = _duration(scenario, config.duration_cap_s)
        progress(f"{case.scenario}: offline, {config.model}, {duration:g} s")
        result = simulate(scenario, duration_s=duration, model=config.model)
        summary = summarise(result.metrics)
        run = CaseRun(case=case, scenario=scenario, metrics=result.metrics, summary=summary,
                      checks=check_run(case, scenario, summary), wall_time_s=result.wall_time_s)
        if config.compare_point_mass and config.model != "point-mass":
            progress(f"{case.scenario}: offline, point-mass, {duration:g} s")
            pm = simulate(scenario, duration_s=duration, model="point-mass")
            run.point_mass = summarise(pm.metrics)
            run.point_mass_difference_m = end_difference_m(result.metrics, pm.metrics)
    except (ScenarioError, SimulationError, AnalysisError) as exc:
        raise ReproduceError(f"{case.scenario}: {exc}") from None
    if config.mavlink and case.mavlink:
        mav_duration = duration if config.mavlink_duration_s is None else min(duration, config.mavlink_duration_s)
        speedup = config.speedup if config.speedup is not None else mavlink_speedup(scenario.vehicle_count)
        progress(f"{case.scenario}: MAVLink loopback, {mav_duration:g} s at {speedup:.3g}x")
        mav = fly_mavlink(case, scenario, duration_s=mav_duration, speedup=speedup)
        trouble = mav.trouble
        if trouble is not None and speedup / 2 >= 1.0:
            progress(f"{case.scenario}: MAVLink again at {speedup / 2:.3g}x ({trouble})")
            retry = fly_mavlink(case, scenario, duration_s=mav_duration, speedup=speedup / 2)
            retry.retried = f"at {speedup:.3g}x: {trouble}"
            retry.wall_time_s += mav.wall_time_s
            mav = retry
        if mav.metrics is not None:
            try:
                mav.summary = summarise(mav.metrics)
                mav.checks = check_run(case, scenario, mav.summary)
                mav.end_difference_m = end_difference_m(mav.metrics, result.metrics)
            except AnalysisError as exc:
                mav.error = (mav.error + "; " if mav.error else "") + str(exc)
        run.mavlink = mav
    return run


def run_sweeps(config: ReproduceConfig, *, progress: Callable[[str], None]) -> Sweeps:
    """The sensitivity sweeps of :mod:`gcs.paper.sweeps`, plus the three eq. (23) readings on both swarms."""
    wall0 = time.perf_counter()
    sweeps = Sweeps()

    def announce(scenario: Scenario) -> None:
        progress(f"sweep: {scenario.name}, {config.sweep_model}")

    kwargs: dict[str, Any] = dict(model=config.sweep_model, duration_s=config.sweep_duration_s, on_run=announce)
    try:
        for key, (printed, continuous) in SWARM_BASES.items():
            base = load_scenario(printed)
            sweeps.k4[key] = run_sweep(k4_variants(base), **kwargs)
            readings = [(float(k), with_field(base, name=f"{base.name}-{reading}", far_field=reading))
                        for k, reading in enumerate(("printed", "continuous", "linear"))]
            sweeps.far_field[key] = run_sweep(readings, **kwargs)
            sweeps.speed[key] = run_sweep(speed_variants(load_scenario(continuous)), **kwargs)
        for reading in ("printed", "continuous"):
            sweeps.fleet_size[reading] = run_sweep(fleet_size_variants(far_field=reading), **kwargs)
    except (ScenarioError, SimulationError, AnalysisError) as exc:
        raise ReproduceError(f"sweep: {exc}") from None
    sweeps.wall_time_s = time.perf_counter() - wall0
    return sweeps


def reproduce(config: ReproduceConfig, *, progress: Callable[[str], None] = lambda message: None) -> Reproduction:
    """Fly every case of :data:`CASES` and the sweeps, draw the figures and write the report.

    Returns the :class:`Reproduction`; the report is at ``config.out_dir / DOC_NAME``.

    Raises:
        ReproduceError: a scenario cannot be flown, or matplotlib is missing for the figures.
        OSError: the report or a figure cannot be written.
    """
    if config.figures:
        try:
            plots.require_matplotlib()
        except plots.PlotError as exc:
            raise ReproduceError(str(exc)) from None
    wall0 = time.perf_counter()
    runs = []
    offline = mav = 0.0
    for case in CASES:
        run = run_case(case, config, progress=progress)
        offline += run.wall_time_s
        if run.mavlink is not None:
            mav += run.mavlink.wall_time_s
        runs.append(run)
    sweeps = run_sweeps(config, progress=progress) if config.sweeps else None
    reproduction = Reproduction(config=config, runs=runs, sweeps=sweeps, offline_wall_s=offline, mavlink_wall_s=mav)
    config.out_dir.mkdir(parents=True, exist_ok=True)
    if config.figures:
        progress("figures")
        for run in runs:
            run.figures = write_case_figures(run, config.out_dir / FIGURES_DIR / run.case.scenario)
    reproduction.total_wall_s = time.perf_counter() - wall0
    (config.out_dir / DOC_NAME).write_text(render(reproduction), encoding="utf-8")
    return reproduction


def write_case_figures(run: CaseRun, out_dir: Path) -> dict[str, Path]:
    """The paper's figures of the offline run (:func:`gcs.record.plots.write_figures`) and, for swarms,
    ``gathering.png``; by file name."""
    try:
        written = {p.name: p for p in plots.write_figures(run.metrics, out_dir)}
    except plots.PlotError as exc:
        raise ReproduceError(f"{run.case.scenario}: {exc}") from None
    if run.scenario.vehicle_count > 1:
        path = out_dir / "gathering.png"
        gathering_figure(run.metrics, run.summary, group_of(run.case.group)).savefig(path)
        written[path.name] = path
    return written


def gathering_figure(metrics: dict[str, Any], summary: FlightSummary, group: Group) -> Any:
    """Each member's distance to the leader over time, r0^α and r^α marked, with the measured
    gather and settle times (solid) and the paper's (dotted): the figure :mod:`gcs.record.plots` lacks."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter

    track = Track.from_metrics(metrics)
    fig = Figure(figsize=(7.0, 4.5), dpi=plots.DPI, layout="constrained")
    ax = fig.add_subplot()
    leader = track.pos_m[:, track.leader]
    for i in range(track.vehicles):
        if i == track.leader:
            continue
        colour = f"C{(i % 9) + (1 if i % 9 >= 3 else 0)}"  # the member colours of gcs.record.plots
        ax.plot(track.t_s, np.linalg.norm(track.pos_m[:, i] - leader, axis=1), color=colour, linewidth=1,
                label=f"member {i}")
    ax.axhline(metrics["r0_alpha_m"], color="k", linestyle="--", linewidth=1, label="r0α")
    ax.axhline(metrics["r_alpha_m"], color="0.4", linestyle="-.", linewidth=1, label="rα")
    # Cyan and red: no member of gcs.record.plots' palette has them (red is the leader's, who is not drawn).
    marks = [("gathered", summary.gathered_s, group.gather_s, "tab:cyan"),
             ("settled", summary.settled_s, group.settle_s, plots.LEADER_COLOUR)]
    for name, measured, paper, colour in marks:
        if measured is not None:
            ax.axvline(measured, color=colour, linewidth=1.2, label=f"{name} {measured:.0f} s")
        if paper is not None:
            ax.axvline(paper, color=colour, linewidth=1.2, linestyle=":", label=f"paper: {name} ~{paper:g} s")
    ax.set_yscale("log")
    low, high = ax.get_ylim()
    ax.yaxis.set_major_locator(FixedLocator([d for d in LOG_TICKS_M if low <= d <= high]))
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance to the leader (m)")
    ax.set_title(f"members joining the leader, {metrics.get('scenario', '?')} ({metrics.get('model', '?')})")
    ax.legend(fontsize=7, ncol=2, loc="best")
    return fig


# Report text. Numbers are formatted here; nothing below types in a result.

def _m(value: float | None, digits: int = 2) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _s(value: float | None) -> str:
    return "never" if value is None else f"{value:.0f} s"


def _at(value: float | None) -> str:
    return "never" if value is None else f"at {value:.0f} s"


def _t(value: float | None) -> str:
    return "never" if value is None else f"{value:.0f}"


def _verdict(ok: bool) -> str:
    return "holds" if ok else "**fails**"


def _checks_cell(checks: Sequence[Check]) -> str:
    failed = [c.name for c in checks if not c.passed]
    return "PASS" if not failed else f"**FAIL**: {', '.join(failed)}"


def _paper_cell(group: Group) -> str:
    parts = []
    if group.gather_s is not None:
        parts.append(f"gather ~{group.gather_s:g}")
    if group.steady_s is not None:
        parts.append(f"stable ~{group.steady_s:g}")
    if group.settle_s is not None:
        parts.append(f"settle ~{group.settle_s:g}")
    return ", ".join(parts) if parts else "–"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _compare_time(measured: float | None, paper: float) -> str:
    """'206 s, 2.9× earlier than the paper's ~600 s' and the like."""
    if measured is None:
        return f"never (paper ~{paper:g} s)"
    ratio = measured / paper if paper > 0 else math.inf
    if abs(ratio - 1.0) <= TIMING_TOLERANCE:
        how = "about as the paper"
    elif ratio < 1.0:
        how = f"{1 / ratio:.1f}× earlier than the paper" if measured > 0 else "from the start, earlier than the paper"
    else:
        how = f"{ratio:.1f}× later than the paper"
    return f"{measured:.0f} s, {how} (~{paper:g} s)"


@dataclass(frozen=True, kw_only=True)
class LeaderDynamics:
    """What eq. (6)-(9) imply for the leader alone (Table I values), from the constants.

    Attributes:
        closing_mps: relative speed towards the target beyond r^τ, k_lt/k_vt, m/s.
        closing_time_constant_s: time constant of reaching it, m/k_vt, s.
        poles: the two real poles inside r^τ, m s² + k_vt s + k_lt/r^τ = 0, 1/s.
        damping_ratio: ζ = k_vt / (2 √(m k_lt / r^τ)).
        slow_time_constant_s: −1/(slow pole), s.
        absolute_damping_lag_m: the steady lag inside r^τ if the damping acted on the leader's own
            velocity instead, k_vt |v_t| r^τ / k_lt, for the paper's |v_t|, m.
        absolute_damping_max_speed_mps: the fastest target such a leader could follow, k_lt/k_vt, m/s.
    """

    closing_mps: float
    closing_time_constant_s: float
    poles: tuple[float, float]
    damping_ratio: float
    slow_time_constant_s: float
    absolute_damping_lag_m: float
    absolute_damping_max_speed_mps: float


def leader_dynamics(params: FieldParams, target_speed_mps: float) -> LeaderDynamics:
    """:class:`LeaderDynamics` of ``params`` for a target at ``target_speed_mps``."""
    m, kv, k, r = params.mass_kg, params.k_vt, params.k_lt, params.r_tau_m
    stiffness = k / r
    root = math.sqrt(max(kv * kv - 4.0 * m * stiffness, 0.0))
    poles = ((-kv + root) / (2.0 * m), (-kv - root) / (2.0 * m))
    return LeaderDynamics(closing_mps=k / kv, closing_time_constant_s=m / kv, poles=poles,
                          damping_ratio=kv / (2.0 * math.sqrt(m * stiffness)),
                          slow_time_constant_s=-1.0 / poles[0],
                          absolute_damping_lag_m=kv * target_speed_mps * r / k,
                          absolute_damping_max_speed_mps=k / kv)


def _figure_cells(run: CaseRun, names: Sequence[str], doc_dir: Path) -> list[str]:
    cells = []
    for name in names:
        path = run.figures.get(name)
        cells.append(f"![{run.case.scenario} {name}]({path.relative_to(doc_dir).as_posix()})" if path else "–")
    return cells


def _figure_block(runs: Sequence[CaseRun], group: Group, doc_dir: Path) -> list[str]:
    """The group's figures, one column per run (GitHub renders images in table cells)."""
    if not any(r.figures for r in runs):
        return ["(figures not drawn in this generation)"]
    header = [f"`{r.case.scenario}` ({'PASS' if r.passed else 'FAIL'})" for r in runs]
    rows = [[cell for r in runs for cell in _figure_cells(r, [name], doc_dir)] for name in group.plots]
    return _table(header, rows)


def _smallest_passing_k4(points: Sequence[SweepPoint], group: Group) -> float | None:
    case = Case(scenario="sweep", group=group.key, label="")
    for point in points:
        if all(c.passed for c in check_run(case, point.scenario, point.summary)):
            return point.value
    return None


def render(rep: Reproduction) -> str:
    """The report (Markdown) of a :class:`Reproduction`."""
    cfg = rep.config
    doc_dir = cfg.out_dir
    out: list[str] = []
    add = out.extend

    def para(text: str) -> None:
        out.extend([text, ""])

    out += ["# Reproducing Dang & Horn, section VI", ""]
    para("This file is generated; do not edit it. It was written by "
         f"`{cfg.command}` (also `python -m gcs reproduce`), which flies every scenario below, checks it against "
         "the paper's words and writes this text and the figures under `figures/`. Every number here comes from "
         "the runs of that generation. The paper is `/work/shared/paper/dang-horn-formation-control.txt`, the "
         "readings of its OCR-damaged equations `ERRATA.md` beside it.")
    mav_note = ("not flown (`--no-mavlink`)" if not cfg.mavlink else
                f"every paper scenario again over MAVLink loopback: a `sitl-fleet` subprocess (PX4 personality, "
                f"{DEFAULT_RATE_HZ:g} Hz setpoints) and `gcs run`'s flight in-process, "
                + (f"at --speedup {cfg.speedup:g}" if cfg.speedup is not None else
                   f"at --speedup {MAVLINK_SPEEDUP_BUDGET:g}/N capped at {MAX_MAVLINK_SPEEDUP:g} "
                   f"for N vehicles")
                + (f", {cfg.mavlink_duration_s:g} s of formation at most (`--mavlink-duration`)"
                   if cfg.mavlink_duration_s is not None else ", for the full scenario duration"))
    cap = (f"at most {cfg.duration_cap_s:g} s each (`--duration-cap`)" if cfg.duration_cap_s
           else "the scenario's duration")
    add([f"* Offline: `gcs simulate` with model `{cfg.model}`, {cap}"
         + ("; again as point masses for comparison." if cfg.compare_point_mass and cfg.model != "point-mass" else "."),
         f"* MAVLink: {mav_note}.",
         f"* Sweeps: {'model `' + cfg.sweep_model + '`' if cfg.sweeps else 'not run (`--no-sweeps`)'}"
         + (f", {cfg.sweep_duration_s:g} s each." if cfg.sweep_duration_s and cfg.sweeps else "."),
         f"* Generation time: {rep.total_wall_s / 60:.1f} min wall (offline cases {rep.offline_wall_s:.0f} s, "
         f"MAVLink {rep.mavlink_wall_s:.0f} s, sweeps {rep.sweeps.wall_time_s if rep.sweeps else 0:.0f} s).", ""])

    _render_summary(rep, out, para)
    _render_definitions(out, para)
    _render_claims(rep, out, para)
    for group in GROUPS:
        runs = [r for r in rep.runs if r.case.group == group.key]
        _render_group(rep, group, runs, out, para, doc_dir)
    _render_leader(rep, out, para)
    _render_far_field(rep, out, para)
    _render_shape(rep, out, para)
    if rep.sweeps is not None:
        _render_sweeps(rep, out, para)
    _render_models(rep, out, para)
    _render_variants(rep, out, para)
    _render_limits(rep, out, para)
    return "\n".join(out).rstrip() + "\n"


def _render_summary(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Headline table", ""]
    para(f"Offline runs, model `{rep.config.model}`. Distances in m, times in s after the formation start. "
         "\"MAVLink Δ\" is the largest distance between a vehicle's position in the offline run and in the MAVLink "
         "flight at the end of the MAVLink flight. Properties: see [Definitions](#definitions); a failing one is "
         "named.")
    rows = []
    for run in rep.runs:
        s, group = run.summary, group_of(run.case.group)
        mav = run.mavlink
        delta = ("–" if mav is None else
                 f"error: {mav.error}" if mav.metrics is None else _m(mav.end_difference_m, 3))
        rows.append([f"`{run.case.scenario}`", run.case.label, _m(s.min_pair_m), _m(s.min_obstacle_m),
                     _m(s.leader_target_final_m, 3), _m(s.max_altitude_error_m, 3), _m(s.max_tilt_deg, 1),
                     _t(s.gathered_s) if run.scenario.vehicle_count > 1 else "–",
                     _t(s.settled_s) if run.scenario.vehicle_count > 1 else "–",
                     _paper_cell(group), delta, _checks_cell(run.checks)])
    out += _table(["scenario", "reading", "min pair", "min obstacle", "leader–target at end", "altitude error",
                   "max tilt (°)", "gathered", "settled", "paper", "MAVLink Δ", "properties"], rows)
    out.append("")
    mav_runs = [r for r in rep.runs if r.mavlink is not None]
    if not mav_runs:
        return
    out += ["### Over MAVLink loopback", ""]
    rows = []
    for run in mav_runs:
        mav = run.mavlink
        assert mav is not None
        s = mav.summary
        if s is None:
            rows.append([f"`{run.case.scenario}`", f"{mav.duration_s:g}", f"{mav.speedup:.3g}",
                         f"{mav.wall_time_s:.0f}"] + ["–"] * 7 + [f"**FAIL**: {mav.error}", mav.retried or "–"])
            continue
        status = _checks_cell(mav.checks)
        retried = f"retried; first attempt {mav.retried}" if mav.retried else None
        notes = "; ".join(x for x in (mav.trouble, retried) if x)
        rows.append([f"`{run.case.scenario}`", f"{s.sim_time_s:g}", f"{mav.speedup:.3g}", f"{mav.wall_time_s:.0f}",
                     _m(s.min_pair_m), _m(s.min_obstacle_m), _m(s.leader_target_final_m, 3),
                     _m(s.max_altitude_error_m, 3), _m(s.max_tilt_deg, 1),
                     _t(s.settled_s) if run.scenario.vehicle_count > 1 else "–",
                     _m(mav.end_difference_m, 3), status, notes or "–"])
    out += _table(["scenario", "formation s", "speedup", "wall s", "min pair", "min obstacle", "leader–target at end",
                   "altitude error", "max tilt (°)", "settled", "Δ offline", "properties", "notes"], rows)
    out.append("")
    para("\"Δ offline\": as \"MAVLink Δ\" above. Notes name what makes a flight unfaithful: the ground station's "
         "warnings that a vehicle went more than half its setpoint timeout without a setpoint (it did not keep up "
         "with the sped-up fleet), vehicles released from the formation, samples with an inactive vehicle; such a "
         "flight is flown again at half the speed-up and the note keeps the first attempt's reason. \"wall s\" "
         "includes any discarded attempt. The MAVLink flights take off from the ground first and start the "
         "formation once every vehicle holds z_d; the offline runs of the planar cases start hovering at z_d, the "
         "same state. Case 1 is 3-D: offline its leader starts at rest on the ground and the field lifts it, over "
         "MAVLink it takes off to z_d first, so its Δ also measures that different start. The tilt over MAVLink "
         "includes the formation's first ticks right after the climb.")


def _render_definitions(out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Definitions", ""]
    out += [
        f"* **gathered**: the r^α graph of the fleet (leader included; an edge wherever two vehicles are within "
        f"r^α = {DEFAULT_FIELD.r_alpha_m:g} m) is connected, i.e. every member reaches the leader through a chain "
        "of vehicles each within r^α of the next. Stronger than \"every member within r^α of a neighbour or the "
        "leader\", which is also "
        "reported.",
        "* **joined** (property): the fleet is gathered at the end of the run.",
        f"* **stable at** (the paper's \"starts set stable\"): the first t at which every pair distance stays within "
        f"{DEFAULT_SETTLE_BAND_M:g} m of its value at t for the next {DEFAULT_STEADY_WINDOW_S:g} s.",
        f"* **settled**: the first time from which every pair distance (leader's pairs included) stays within "
        f"{DEFAULT_SETTLE_BAND_M:g} m of its final value, if that lasts at least {DEFAULT_HOLD_S:g} s before the "
        f"end of the run; \"never\" otherwise.",
        f"* **reached**: the first time the leader is within {DEFAULT_REACH_M:g} m of the target.",
        f"* Properties: **safety** closest pair ≥ the scenario's safety distance ({DEFAULT_SAFETY_DISTANCE_M:g} m in "
        f"every scenario here); **clearance** closest vehicle-obstacle distance ≥ the scenario's clearance "
        f"({DEFAULT_MIN_OBSTACLE_CLEARANCE_M:g} m); **reach** leader ≤ {DEFAULT_REACH_M:g} m from the target at the "
        f"end; **altitude** error ≤ {ALTITUDE_TOLERANCE_M:g} m once at z_d and never more than that above it; "
        f"**joined**; **gather** / **settle**: no later than {CLAIM_SLACK:g}× the paper's time.",
        f"* Altitude error and tilt are measured once every vehicle has reached z_d (within "
        f"{DEFAULT_ALTITUDE_CAPTURE_M:g} m); distances are 3-D.",
        "* Figures: `gcs.record.plots` (trajectory, top-down tracks with the fleet and its r^α links at five instants, "
        "pair distances, altitude, leader-target distance) and `gathering.png`, drawn by `gcs.paper.reproduce` "
        "because `gcs.record.plots` has no such figure: each member's distance to the leader, log scale, with the "
        "measured gather and settle times (solid) and the paper's (dotted).",
        ""]


def _render_claims(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## The paper's claims: which hold", ""]
    items: list[str] = []
    c1, c2 = rep.run("paper-case1"), rep.run("paper-case2")
    if c1 is not None:
        s = c1.summary
        ok = _passed(c1, "reach")
        items.append(f"Case 1, the leader reaches the static target: {_verdict(ok)}. It is within "
                     f"{DEFAULT_REACH_M:g} m at {_s(s.reached_s)} and {_m(s.leader_target_final_m, 3)} m away after "
                     f"{s.sim_time_s:g} s.")
        ok = _passed(c1, "altitude")
        items.append(f"Case 1, \"the altitude of the leader is always kept stable\": {_verdict(ok)}. In this 3-D "
                     f"case the field itself lifts the leader from the ground (overdamped, like the horizontal "
                     f"approach): it is within {ALTITUDE_TOLERANCE_M:g} m of z_d at {_s(s.altitude_reached_s)} and "
                     f"never above z_d by more than {_m(max(s.max_overshoot_m, 0.0), 3)} m."
                     + (f" (Its \"altitude error\" of {_m(s.max_altitude_error_m, 3)} m in the tables is the capture "
                        f"band itself: the climb approaches z_d from below.)" if s.max_overshoot_m <= 0.01 else ""))
    if c2 is not None:
        s = c2.summary
        items.append(f"Case 2, \"the trajectory of the leader is always to reach the trajectory of the target\": "
                     f"{_verdict(_passed(c2, 'reach'))}. Within {DEFAULT_REACH_M:g} m at {_s(s.reached_s)}, "
                     f"{_m(s.leader_target_final_m, 3)} m at the end; no steady lag (see "
                     f"[The leader and the target](#the-leader-and-the-target)).")
    for key in ("three", "seven"):
        group = group_of(key)
        runs = [r for r in rep.runs if r.case.group == key and r.case.variant_of is None]
        for run in runs:
            s = run.summary
            name = f"`{run.case.scenario}` ({run.case.label})"
            vacuous = all(p.distance_m > run.scenario.field.r_beta_m for p in s.obstacle_passes)
            items.append(f"{group.title}, {name}, no collision and obstacles avoided: "
                         f"{_verdict(_passed(run, 'safety') and _passed(run, 'clearance'))}. Closest pair "
                         f"{_m(s.min_pair_m)} m (safety {run.scenario.safety_distance_m:g} m), closest obstacle "
                         f"{_m(s.min_obstacle_m)} m (clearance {run.scenario.min_obstacle_clearance_m:g} m)"
                         + ("; vacuously for the obstacles: no vehicle ever came within r^β of one."
                            if vacuous else "."))
            r_beta = run.scenario.field.r_beta_m
            passes = "; ".join(f"obstacle {k + 1} closest at {p.t_s:.0f} s ({p.distance_m:.1f} m, vehicle {p.vehicle}"
                               + (")" if p.distance_m <= r_beta
                                  else f", never inside r^β = {r_beta:g} m: it never acts)")
                               for k, p in enumerate(s.obstacle_passes))
            if group.obstacle_s:
                matches = [abs(p.t_s - t) <= TIMING_TOLERANCE * t for p, t in zip(s.obstacle_passes, group.obstacle_s)]
                items.append(f"{group.title}, {name}, obstacles passed at "
                             f"{' and '.join(f'~{t:g} s' for t in group.obstacle_s)}: "
                             f"{'holds' if all(matches) else '**timing differs**'}. Measured: {passes}.")
            if key == "seven":
                items.append(f"{group.title}, {name}, \"at t=0 there are no communications between members\": "
                             f"{_verdict(s.member_links_at_start == 0)}. {s.member_links_at_start} member pairs start "
                             f"within r^α (ERRATA: p5–p6 at r0^α, p1–p3 at exactly r^α).")
                items.append(f"{group.title}, {name}, \"members have found their swarm\" by ~{group.gather_s:g} s: "
                             f"{_verdict(_passed(run, 'gather'))}. Gathered: "
                             f"{_compare_time(s.gathered_s, group.gather_s or 0)}; "
                             f"every member within r^α of another vehicle: {_at(s.accompanied_s)}.")
                if group.steady_s is not None:
                    ok = s.first_steady_s is not None and s.first_steady_s <= CLAIM_SLACK * group.steady_s
                    items.append(f"{group.title}, {name}, \"starts set stable at t=200s\": {_verdict(ok)}. "
                                 f"First stable: {_compare_time(s.first_steady_s, group.steady_s)}.")
                broken = (s.first_steady_s is not None and s.settled_s is not None
                          and s.settled_s > s.first_steady_s + DEFAULT_STEADY_WINDOW_S)
                items.append(f"{group.title}, {name}, \"broken while avoiding this obstacle and then reset\": "
                             f"{_verdict(broken)}. "
                             + (f"Stable at {s.first_steady_s:.0f} s, disturbed, settled for good at "
                                f"{s.settled_s:.0f} s." if broken else
                                f"First stable at {_s(s.first_steady_s)}, settled for good at {_s(s.settled_s)}: "
                                f"no break and reset is seen."))
            if group.settle_s is not None:
                items.append(f"{group.title}, {name}, the formation is stable for good from ~{group.settle_s:g} s: "
                             f"{_verdict(_passed(run, 'settle'))}. Settled: "
                             f"{_compare_time(s.settled_s, group.settle_s)}; the fleet is "
                             f"{'gathered' if s.gathered_from_s is not None else '**not gathered**'} at the end.")
    for key in ("three", "seven"):
        for run in (r for r in rep.runs if r.case.group == key and r.case.variant_of is None):
            s = run.summary
            if s.fig1_deviation_m is None:
                continue
            shape = "the equilateral triangle of side r0^α" if run.scenario.vehicle_count == 3 else "the hexagon"
            items.append(f"`{run.case.scenario}` ends in Fig. 1's configuration ({shape}): "
                         f"{_verdict(s.fig1_deviation_m <= 2 * DEFAULT_SETTLE_BAND_M)}. Its sorted pair distances "
                         f"differ from it by up to {s.fig1_deviation_m:.1f} m "
                         f"(see [Formation shape](#formation-shape)).")
    out += [f"{k + 1}. {item}" for k, item in enumerate(items)]
    out.append("")
    held = sum(1 for item in items if ": holds." in item)
    para(f"{held} of {len(items)} statements hold; the others fail or their timing differs, as marked.")


def _passed(run: CaseRun, name: str) -> bool:
    return all(c.passed for c in run.checks if c.name == name)


def _render_group(rep: Reproduction, group: Group, runs: Sequence[CaseRun], out: list[str],
                  para: Callable[[str], None], doc_dir: Path) -> None:
    out += [f"## {group.title} ({group.figures})", ""]
    para(f"> {group.quote}")
    rows = []
    for run in runs:
        s = run.summary
        passes = ", ".join(f"{p.t_s:.0f} s ({p.distance_m:.1f} m)" for p in s.obstacle_passes) or "–"
        swarm = run.scenario.vehicle_count > 1
        rows.append([f"`{run.case.scenario}`", run.case.label, _s(s.reached_s), _m(s.leader_target_final_m, 3),
                     _s(s.gathered_s) if swarm else "–", _s(s.accompanied_s) if swarm else "–",
                     _s(s.first_steady_s) if swarm else "–", _s(s.settled_s) if swarm else "–", passes,
                     _checks_cell(run.checks)])
    out += _table(["scenario", "reading", "reached", "leader–target at end", "gathered", "each member accompanied",
                   "stable at", "settled", "closest obstacle approach", "properties"], rows)
    out.append("")
    for run in runs:
        failed = [c for c in run.checks if not c.passed]
        if failed:
            para(f"`{run.case.scenario}` fails: " + "; ".join(f"{c.name} ({c.detail})" for c in failed) + ".")
    out += _figure_block(runs, group, doc_dir)
    out.append("")


def _render_leader(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    c2 = rep.run("paper-case2")
    base = c2.scenario if c2 is not None else load_scenario("paper-case2")
    speed = float(np.linalg.norm(base.target.velocity_mps(0.0)))
    p = base.field
    dyn = leader_dynamics(p, speed)
    out += ["## The leader and the target", ""]
    para(f"Beyond r^τ = {p.r_tau_m:g} m the attraction (9) saturates at k_lt = {p.k_lt:g} N and the damping (6) "
         f"acts on the velocity relative to the target, so the relative motion obeys m r̈ = −k_lt n − k_vt ṙ "
         f"whatever the target's (constant) velocity: the leader closes at k_lt/k_vt = {dyn.closing_mps:.3f} m/s "
         f"relative to "
         f"the target (reached with time constant m/k_vt = {dyn.closing_time_constant_s:.2f} s), i.e. it flies at up "
         f"to |v_t| + {dyn.closing_mps:.3f} = {speed + dyn.closing_mps:.3f} m/s over ground for the paper's "
         f"|v_t| = {speed:.3f} m/s. Inside r^τ the spring is k_lt/r^τ = {p.k_lt / p.r_tau_m:.3g} N/m against "
         f"k_vt = {p.k_vt:g} N s/m: ζ = {dyn.damping_ratio:.1f}, poles {dyn.poles[0]:.4f} and {dyn.poles[1]:.3f} 1/s, "
         f"so the last metres take a slow time constant of {dyn.slow_time_constant_s:.0f} s "
         f"({dyn.slow_time_constant_s * math.log(p.r_tau_m / DEFAULT_REACH_M):.0f} s from r^τ down to "
         f"{DEFAULT_REACH_M:g} m). A constant-velocity target leaves no steady lag; the leader does keep up. Had "
         f"the damping acted on the leader's own velocity, it would top out at "
         f"{dyn.absolute_damping_max_speed_mps:.3f} m/s over ground and trail the paper's target by "
         f"k_vt |v_t| r^τ / k_lt = {dyn.absolute_damping_lag_m:.1f} m.")
    rows = []
    for run in rep.runs:
        if run.case.variant_of is not None:
            continue
        s = run.summary
        d0 = float(np.linalg.norm(start_positions_m(run.scenario)[run.scenario.leader]
                                  - run.scenario.target.position_m(0.0)))
        estimate = (max(d0 - p.r_tau_m, 0.0) / dyn.closing_mps
                    + dyn.slow_time_constant_s * math.log(min(d0, p.r_tau_m) / DEFAULT_REACH_M))
        rows.append([f"`{run.case.scenario}`", f"{d0:.0f}", f"{estimate:.0f}", _s(s.reached_s),
                     _m(s.leader_target_final_m, 3)])
    para("Time to reach the target, measured and estimated as (d0 − r^τ)/(k_lt/k_vt) + τ_slow "
         f"ln(min(d0, r^τ)/{DEFAULT_REACH_M:g} m) (d0: the leader's start distance from the target; the estimate "
         "ignores the obstacles and the start from rest):")
    out += _table(["scenario", "d0 (m)", "estimate (s)", "reached", "leader–target at end (m)"], rows)
    out.append("")
    if rep.sweeps is not None and rep.sweeps.speed:
        para("The target-speed sweep ([Sensitivity sweeps](#sensitivity-sweeps)) shows how much the reach time "
             "varies with the target speed.")


def _render_far_field(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Eq. (23): which reading reproduces the paper", ""]
    p = load_scenario("paper-seven").field
    cont = 2.0 * p.k3 * (p.r_alpha_m - p.r0_alpha_m)
    printed_v, cont_v = p.k4 / p.k_vl, cont / p.k_vl
    seven = load_scenario("paper-seven")
    lead = seven.initial_positions_m[seven.leader]
    d0 = np.linalg.norm(np.delete(seven.initial_positions_m, seven.leader, axis=0) - lead, axis=1)
    para(f"A member beyond r^α feels only the leader's far field and the damping k_vl (v_i − v_l) towards the "
         f"leader's velocity (22), so it copies the leader's velocity and closes in at |F|/k_vl relative to it: "
         f"{printed_v:.4f} m/s as printed (F = −k4 = −{p.k4:g} N) and {cont_v:.2f} m/s with the continuous reading "
         f"(F = −2k3(r^α − r0^α) = −{cont:g} N). The seven-robot members start "
         f"{d0.min():.0f}–{d0.max():.0f} m "
         f"from the leader; alone, the farthest would need {(d0.max() - p.r_alpha_m) / printed_v:.0f} s to reach "
         f"r^α as "
         f"printed and {(d0.max() - p.r_alpha_m) / cont_v:.0f} s with the continuous reading. The \"linear\" "
         f"reading (F = −k4 d) pulls with {p.k4 * p.r_alpha_m:g} N at r^α and more further out.")
    sw = rep.sweeps
    if sw is not None and sw.far_field:
        rows = []
        for key, points in sw.far_field.items():
            for point, reading in zip(points, ("printed", "continuous", "linear")):
                s = point.summary
                farthest = s.leader_member_final_m[-1] if s.leader_member_final_m else None
                rows.append([group_of(key).title, reading, _s(s.gathered_s), _s(s.settled_s), _m(s.min_pair_m),
                             _m(s.min_obstacle_m), _m(farthest, 0)])
        para(f"All three readings on both swarms ({sw.far_field['three'][0].scenario.duration_s:g} s, model "
             f"`{rep.config.sweep_model}`):")
        out += _table(["swarm", "eq. (23) beyond r^α", "gathered", "settled", "min pair", "min obstacle",
                       "farthest member from the leader at the end (m)"], rows)
        out.append("")
    three = rep.run("paper-three")
    if three is not None and three.summary.leader_member_final_m:
        para(_lost_member_text(three, printed_v))
    seven_run, cont_run = rep.run("paper-seven"), rep.run("paper-seven-continuous")
    if seven_run is not None and cont_run is not None:
        g = group_of("seven")
        smallest = _smallest_passing_k4(sw.k4["seven"], g) if sw is not None and "seven" in sw.k4 else None
        below = [k for k in K4_GRID if smallest is not None and k < smallest]
        need = ("more than any k4 of the grid" if smallest is None else
                f"at least {smallest:g} N of the k4 grid" + (f" ({below[-1]:g} N is not enough)" if below else ""))
        para(f"So the damaged eq. (23) must give a pull beyond r^α of {need} for the paper's seven-robot "
             f"narrative: as printed the swarm gathers {_at(seven_run.summary.gathered_s)} and settles "
             f"{_at(seven_run.summary.settled_s)}; with the continuous reading it gathers "
             f"{_at(cont_run.summary.gathered_s)} and settles {_at(cont_run.summary.settled_s)} "
             f"(paper: ~{g.gather_s:g} s and ~{g.settle_s:g} s). See the k4 sweep for the values in between.")


def _lost_member_text(run: CaseRun, closing_mps: float) -> str:
    """What became of the member that ends farthest from the leader (three robots, as printed)."""
    track = Track.from_metrics(run.metrics)
    leader = track.pos_m[:, track.leader]
    members = [i for i in range(track.vehicles) if i != track.leader]
    far = max(members, key=lambda i: float(np.linalg.norm(track.pos_m[-1, i] - leader[-1])))
    to_leader = np.linalg.norm(track.pos_m[:, far] - leader, axis=1)
    r_beta = run.scenario.field.r_beta_m
    text = (f"As printed, the three-robot swarm loses member {far}: it starts {to_leader[0]:.0f} m from the leader, "
            f"is {to_leader.min():.0f} m from it at the closest and {to_leader[-1]:.0f} m at the end.")
    if track.obstacles_m.shape[1]:
        gap = np.linalg.norm(track.pos_m[:, far][:, None, :] - track.obstacles_m, axis=2)  # (T, M)
        inside = (gap <= r_beta).any(axis=1)
        if inside.any():
            k = int(np.argmax(inside))
            o = int(np.argmin(gap[k]))
            dwell = float(inside.sum()) * float(np.median(np.diff(track.t_s))) if track.t_s.size > 1 else 0.0
            speed = np.linalg.norm(np.diff(track.pos_m[:, far], axis=0), axis=1) / np.diff(track.t_s)
            lspeed = np.linalg.norm(np.diff(leader, axis=0), axis=1) / np.diff(track.t_s)
            ins = inside[1:]
            text += (f" It first enters an obstacle's r^β (obstacle {o + 1}) at {track.t_s[k]:.0f} s and spends "
                     f"{dwell:.0f} s in all inside the obstacles' r^β, "
                     f"moving at {speed[ins].mean():.2f} m/s on average against the leader's {lspeed[ins].mean():.2f} "
                     f"m/s: the obstacle's repulsion and its damping −k_vo v_i (against a static obstacle, so on the "
                     f"absolute velocity) outweigh the {run.scenario.field.k4:g} N pull, and the gap it opens can only "
                     f"close at {closing_mps:.4f} m/s.")
        else:
            text += f" It never comes within r^β = {r_beta:g} m of an obstacle."
    text += (" The paper says the distances between the robots are constant from ~600 s on with the swarm on the "
             "target's trajectory, which the printed constant does not give.")
    return text


def _render_shape(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Formation shape", ""]
    para("Section IV's argument (ERRATA) shows only that an isolated pair is stable at d = r0^α; V jumps by "
         "k3(r^α − r0^α)² whenever a neighbour enters or leaves N^α, a pair beyond r^α feels nothing (so any "
         "separation beyond r^α is also an equilibrium), and the leader feels no member. Fig. 1 is therefore not "
         "what the law converges to. Measured final shapes (Fig. 1a read as the equilateral triangle of side r0^α, "
         "Fig. 1b as the hexagon, centre and six at r0^α):")
    rows = []
    for run in rep.runs:
        s = run.summary
        if run.scenario.vehicle_count < 2:
            continue
        rows.append([f"`{run.case.scenario}`", ", ".join(f"{d:.1f}" for d in s.leader_member_final_m),
                     f"{s.pairs_at_r0} of {len(s.final_pairs_m)}", _m(s.fig1_deviation_m, 1)])
    out += _table(["scenario", "leader–member distances at the end (m)", "pairs at r0^α ± 1 m",
                   "max deviation from Fig. 1 (m)"], rows)
    out.append("")
    parts = []
    for run in rep.runs:
        s = run.summary
        if run.scenario.vehicle_count < 2:
            continue
        r0 = run.scenario.field.r0_alpha_m
        at_r0 = sum(1 for d in s.leader_member_final_m if abs(d - r0) <= DEFAULT_SETTLE_BAND_M)
        parts.append(f"`{run.case.scenario}` {at_r0} of {len(s.leader_member_final_m)}")
    para("Members at r0^α ± 1 m from the leader at the end: " + "; ".join(parts) + ". The leader-member spring (23) "
         "always acts, but the leader feels no member, members further than r^α apart do not interact at all, and "
         "crowded members push each other off r0^α: the final angles and spacings are whatever the approach left.")


def _sweep_rows(points: Sequence[SweepPoint], fmt: Callable[[float], str]) -> list[list[str]]:
    rows = []
    for point in points:
        s = point.summary
        rows.append([fmt(point.value), _s(s.reached_s), _m(s.leader_target_final_m, 3), _s(s.gathered_s),
                     _s(s.settled_s), _m(s.min_pair_m), _m(s.min_obstacle_m)])
    return rows


_SWEEP_HEADER = ["reached", "leader–target at end", "gathered", "settled", "min pair", "min obstacle"]


def _render_sweeps(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    sw = rep.sweeps
    assert sw is not None
    out += ["## Sensitivity sweeps", ""]
    para(f"Offline, model `{rep.config.sweep_model}` (justified in [Point mass or quadrotor](#point-mass-or-"
         f"quadrotor)), each scenario's full duration unless stated. Grids: k4 "
         f"{', '.join(f'{k:g}' for k in K4_GRID)} N; "
         f"target speed {', '.join(f'{v:g}' for v in TARGET_SPEED_GRID_MPS)} m/s; fleet size "
         f"{', '.join(str(n) for n in FLEET_SIZE_GRID)}.")
    for key, points in sw.k4.items():
        group = group_of(key)
        out += [f"### k_i^l4, {group.title.lower()} (eq. (23) as printed)", ""]
        out += _table(["k4 (N)"] + _SWEEP_HEADER + ["properties"],
                      [row + [_checks_cell(check_run(Case(scenario='sweep', group=key, label=''), p.scenario,
                                                     p.summary))]
                       for row, p in zip(_sweep_rows(points, lambda v: f"{v:g}"), points)])
        out.append("")
        smallest = _smallest_passing_k4(points, group)
        variant = next((c for c in CASES if c.group == key and c.variant_of is not None), None)
        variant_k4 = load_scenario(variant.scenario).field.k4 if variant is not None else None
        para(f"Smallest k4 of the grid for which every property holds: "
             f"{'none' if smallest is None else f'{smallest:g} N'}"
             + (f"; the variant `{variant.scenario}` uses {variant_k4:g} N"
                + (" (agrees)." if smallest is not None and variant_k4 == smallest
                   else " (**disagrees**: re-derive it).")
                if variant is not None else ".")
             + " k4 = 1.2 N as printed is the continuous reading exactly.")
    for key, points in sw.speed.items():
        group = group_of(key)
        out += [f"### Target speed, {group.title.lower()} (continuous reading)", ""]
        out += _table(["target speed (m/s)"] + _SWEEP_HEADER, _sweep_rows(points, lambda v: f"{v:g}"))
        out.append("")
    spans = []
    for key, points in sw.speed.items():
        reached = [p.summary.reached_s for p in points]
        never = sum(1 for r in reached if r is None)
        got = [r for r in reached if r is not None]
        title = group_of(key).title.lower()
        spans.append(f"{title}: reached between {min(got):.0f} and {max(got):.0f} s"
                     + (f", {never} speed(s) never" if never else "") if got else f"{title}: never")
    para("Once the relative velocity has settled, the leader's motion relative to the target does not depend on the "
         "target's velocity, and the members damp towards the leader's velocity; what the speed does change is the "
         "start (the leader starts at rest, i.e. at −v_t relative to the target) and the geometry of the obstacle "
         "encounters, whose damping acts on the absolute velocity. Across the speeds: " + "; ".join(spans) + ".")
    for reading, points in sw.fleet_size.items():
        out += [f"### Fleet size, eq. (23) {reading}", ""]
        example = points[0].scenario
        out += _table(["vehicles"] + _SWEEP_HEADER + ["member pairs within r^α at t = 0", "wall s"],
                      [row + [str(p.summary.member_links_at_start), f"{p.wall_time_s:.1f}"]
                       for row, p in zip(_sweep_rows(points, lambda v: f"{v:.0f}"), points)])
        out.append("")
    para(f"Layout (`gcs.paper.sweeps.jittered_swarm`, seed {DEFAULT_SEED}): a square grid {DEFAULT_GRID_SPACING_M:g} m "
         f"apart, each vehicle moved by up to ±{DEFAULT_GRID_JITTER_M:g} m uniformly in x and y; the leader is the "
         f"vehicle nearest the centre; the paper's seven-robot target and obstacle offsets from the leader, pushed "
         f"out by the grid's half-diagonal; {example.duration_s:g} s.")


def _render_models(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    runs = [r for r in rep.runs if r.point_mass is not None]
    if not runs:
        return
    out += ["## Point mass or quadrotor", ""]
    para("The same scenarios as point masses, model (1) exactly, against the quadrotor runs above: the quadrotor "
         "tracks its reference (position, velocity and acceleration feed-forward) so closely that the sweeps may use "
         "point masses.")
    rows = []
    for run in runs:
        q, pm = run.summary, run.point_mass
        assert pm is not None
        rows.append([f"`{run.case.scenario}`", _m(run.point_mass_difference_m, 3),
                     f"{_m(q.min_pair_m)} / {_m(pm.min_pair_m)}", f"{_m(q.min_obstacle_m)} / {_m(pm.min_obstacle_m)}",
                     *((f"{_t(q.gathered_s)} / {_t(pm.gathered_s)}", f"{_t(q.settled_s)} / {_t(pm.settled_s)}")
                       if run.scenario.vehicle_count > 1 else ("–", "–"))])
    out += _table(["scenario", "largest end-position difference (m)", "min pair q / pm", "min obstacle q / pm",
                   "gathered q / pm", "settled q / pm"], rows)
    out.append("")
    mav = [r for r in rep.runs if r.mavlink is not None and r.mavlink.end_difference_m is not None]
    if mav:
        worst = max(mav, key=lambda r: r.mavlink.end_difference_m or 0.0)
        para(f"Offline and MAVLink flights end at most {worst.mavlink.end_difference_m:.3f} m apart "
             f"(`{worst.case.scenario}`); see the MAVLink table.")


def _render_variants(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    variants = [r for r in rep.runs if r.case.variant_of is not None]
    if not variants:
        return
    out += ["## Variants added", ""]
    para("Where a claim fails with the paper's constants, the smallest change of the k4 grid that makes it hold, "
         "as its own scenario file in `gcs/scenarios/` (the paper scenarios are unchanged):")
    for run in variants:
        base = load_scenario(run.case.variant_of or "")
        base_run = rep.run(run.case.variant_of or "")
        fixed = [c.name for c in run.checks if c.passed
                 and base_run is not None and not _passed(base_run, c.name)]
        out.append(f"* `{run.case.scenario}`: `{run.case.variant_of}` with k4 = {run.scenario.field.k4:g} N instead "
                   f"of {base.field.k4:g} N (eq. (23) as printed). Makes {', '.join(fixed) or 'nothing'} hold; "
                   f"properties: {_checks_cell(run.checks)}; gathered {_s(run.summary.gathered_s)}, settled "
                   f"{_s(run.summary.settled_s)}.")
    out.append("")


def _render_limits(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Limits of this reproduction", ""]
    items = [
        "The paper's figures are not in its OCR text: the comparison is with the times and events its text gives.",
        "Fig. 1 is not in the text; 1a is read as the equilateral triangle of side r0^α.",
        "The offline runs start hovering at z_d (the swarm cases); the MAVLink flights take off first, and their "
        "formation starts once every vehicle holds z_d.",
        "The λ gains of the backstepping loops are the errata's suggestions (the paper gives none).",
    ]
    if rep.config.mavlink_duration_s is not None:
        items.append(f"The MAVLink flights were cut to {rep.config.mavlink_duration_s:g} s (`--mavlink-duration`): "
                     "their settle and reach properties are checked on that shorter flight.")
    if rep.config.duration_cap_s is not None:
        items.append(f"Every offline case was cut to {rep.config.duration_cap_s:g} s (`--duration-cap`).")
    out += [f"* {item}" for item in items]
    out.append("")
