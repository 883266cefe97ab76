"""Flying the reproduction's cases: offline on the full quadrotor model and as point masses
(:func:`gcs.offline.simulate.simulate`), over MAVLink loopback against a ``sitl-fleet`` subprocess
(:func:`gcs.flight.demo.fly_demo`), and the sensitivity sweeps; each run judged as it lands. A
group that compares the setpoint forms (:attr:`gcs.paper.claims.Group.compare_setpoint_forms`) is
flown in both, offline and over MAVLink, each MAVLink flight with a ``.tlog`` (in a temporary
directory) that gives the leader's lag behind its setpoints.

Speed-up: the ground station runs on vehicle time but must keep up with the fleet; the
default gives each flight :data:`MAVLINK_SPEEDUP_BUDGET` vehicle-speedups (13x for three
vehicles, 5.7x for seven, at most 20x), which a loaded two-core machine sustains. A flight
whose ground station fell behind (the flight's :class:`~gcs.flight.events.SetpointGapWarning`
events, a vehicle that left its external mode or went stale) is flown once more at half the
speed-up, and the run keeps the discarded attempt.
"""
from __future__ import annotations

import asyncio
import functools
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gcs.defaults import (DEFAULT_MODEL, DEFAULT_OUT_DIR, DEFAULT_RATE_HZ, MAVLINK_SPEEDUP_BUDGET, MAX_MAVLINK_SPEEDUP,
                          DEFAULT_SETPOINT_FORM, MODELS, Model, SetpointForm)
from gcs.flight.events import SetpointGapWarning
from gcs.offline.simulate import SETPOINT_LAG_WINDOW_S, SimulationError, simulate
from gcs.paper.claims import CASES, SWARM_BASES, Case, group_of
from gcs.paper.flight_analysis import AnalysisError, FlightSummary, end_difference_m, summarise
from gcs.paper.sweeps import SweepPoint, fleet_size_variants, k4_variants, run_sweep, speed_variants
from gcs.study.runner import RunnerError, open_runner
from gcs.study.variants import with_field
from gcs.paper.verdicts import (ClaimVerdicts, K4Verdict, RunVerdict, Trouble, check_run, flight_troubles,
                                judge_claims, judge_k4_sweep)
from gcs.record.setpoint_lag import SetpointLag, setpoint_lag
from gcs.scenarios.scenario import Scenario, ScenarioError, load_scenario

MAVLINK_AUTOPILOT = "px4"


class ReproduceError(RuntimeError):
    """The reproduction cannot run (bad settings, no matplotlib, a scenario missing); one line."""


class ReproduceInterrupted(Exception):
    """A signal (Ctrl-C, SIGTERM, SIGHUP) ended a MAVLink flight: the reproduction stops, writing nothing."""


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
    sweep_model: Model = "point-mass"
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


@dataclass(kw_only=True)
class MavlinkRun:
    """A MAVLink loopback flight: its metrics (None if it never flew), or the error that ended it.

    Attributes:
        setpoint_gap_warnings: the flight's warnings that the ground station fell behind.
        verdict: the checks of the flight (None: it has no metrics to judge).
        end_difference_m: largest distance between a vehicle's offline and MAVLink end positions, m.
        discarded: the earlier, faster attempt this flight replaced, for its troubles.
        setpoints: the form of its setpoints.
        setpoint_lag: the leader's lag behind its setpoints, from the flight's ``.tlog`` (None: not recorded).
    """

    metrics: dict[str, Any] | None
    error: str | None
    speedup: float
    duration_s: float
    wall_time_s: float
    setpoint_gap_warnings: tuple[SetpointGapWarning, ...] = ()
    summary: FlightSummary | None = None
    verdict: RunVerdict | None = None
    end_difference_m: float | None = None
    discarded: MavlinkRun | None = None
    setpoints: SetpointForm = DEFAULT_SETPOINT_FORM
    setpoint_lag: SetpointLag | None = None

    @property
    def troubles(self) -> tuple[Trouble, ...]:
        """Why this flight is not a faithful run of the formation (empty: it is)."""
        return flight_troubles(error=self.error, setpoint_gap_warnings=self.setpoint_gap_warnings,
                               metrics=self.metrics)

    @property
    def trouble(self) -> str | None:
        """:attr:`troubles` for a reader, one line (None: none)."""
        return "; ".join(t.reason for t in self.troubles) or None

    @property
    def lagging(self) -> bool:
        """The ground station warned that it fell behind the fleet."""
        return bool(self.setpoint_gap_warnings)


@dataclass(frozen=True, kw_only=True)
class PositionFormRun:
    """The case flown offline once more with position-only setpoints (the paper's control form).

    Attributes:
        metrics: the run's metrics (``setpoints`` "position"; ``leader_setpoint_lag_m`` is the lag).
        summary: the run analysed as the default form's is.
        wall_time_s: its wall time, s.
        mavlink: the same form over MAVLink loopback (None: not flown).
    """

    metrics: dict[str, Any]
    summary: FlightSummary
    wall_time_s: float
    mavlink: MavlinkRun | None = None


@dataclass(kw_only=True)
class CaseRun:
    """Everything flown for one :class:`~gcs.paper.claims.Case`; ``position_form`` only for a group that
    compares the setpoint forms (on the quadrotor model: a point mass is where its setpoint is)."""

    case: Case
    scenario: Scenario
    metrics: dict[str, Any]
    summary: FlightSummary
    verdict: RunVerdict
    wall_time_s: float
    point_mass: FlightSummary | None = None
    point_mass_difference_m: float | None = None
    mavlink: MavlinkRun | None = None
    position_form: PositionFormRun | None = None
    figures: dict[str, Path] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every check of the offline run holds."""
        return self.verdict.passed


@dataclass(kw_only=True)
class Sweeps:
    """The sweep results, by swarm or reading (lists of :class:`~gcs.paper.sweeps.SweepPoint`), and
    the k4 sweeps judged."""

    k4: dict[str, list[SweepPoint]] = field(default_factory=dict)
    k4_verdicts: dict[str, K4Verdict] = field(default_factory=dict)
    far_field: dict[str, list[SweepPoint]] = field(default_factory=dict)
    speed: dict[str, list[SweepPoint]] = field(default_factory=dict)
    fleet_size: dict[str, list[SweepPoint]] = field(default_factory=dict)
    wall_time_s: float = 0.0


@dataclass(kw_only=True)
class Reproduction:
    """The whole reproduction: every case, the verdicts on the paper's statements, the sweeps, timings."""

    config: ReproduceConfig
    runs: list[CaseRun]
    claims: ClaimVerdicts
    sweeps: Sweeps | None
    offline_wall_s: float = 0.0
    mavlink_wall_s: float = 0.0
    total_wall_s: float = 0.0

    def run(self, scenario: str) -> CaseRun | None:
        return next((r for r in self.runs if r.case.scenario == scenario), None)


def fly_mavlink(case: Case, scenario: Scenario, *, duration_s: float, speedup: float,
                setpoints: SetpointForm = DEFAULT_SETPOINT_FORM, track_dir: Path | None = None) -> MavlinkRun:
    """Fly ``case`` over MAVLink loopback against a ``sitl-fleet`` subprocess, its setpoints in form
    ``setpoints``; with ``track_dir``, record a ``.tlog`` there and measure the leader's setpoint lag
    from it. Never raises for a failed flight (the :class:`MavlinkRun` carries the error)."""
    from gcs.flight.demo import fly_demo  # the flight stack loads only when a flight is flown
    from gcs.flight.run import FlightFailed
    from gcs.flight.setpoint_track import TrackError, leader_track, recording

    wall0 = time.perf_counter()
    metrics: dict[str, Any] | None = None
    error: str | None = None
    warnings: tuple[SetpointGapWarning, ...] = ()
    lag: SetpointLag | None = None
    log = None
    try:
        if track_dir is not None:
            log = recording(track_dir / f"{case.scenario}-{setpoints}-{speedup:g}x.tlog")
        result = asyncio.run(fly_demo(scenario, case.scenario, speedup=speedup, autopilot=MAVLINK_AUTOPILOT,
                                      duration_s=duration_s, rate_hz=DEFAULT_RATE_HZ, log=log, setpoints=setpoints))
        if result.interrupted:  # the user asked to stop: not a flight to fly again at half the speed-up
            raise ReproduceInterrupted(f"{case.scenario}: interrupted during its MAVLink flight; vehicles landed")
        metrics, warnings = result.metrics, result.setpoint_gap_warnings
    except FlightFailed as exc:
        metrics, error, warnings = exc.metrics, str(exc), exc.setpoint_gap_warnings
    except asyncio.CancelledError:  # a signal while sitl-fleet started
        raise ReproduceInterrupted(f"{case.scenario}: interrupted while starting its MAVLink flight") from None
    except OSError as exc:
        error = f"cannot fly over MAVLink: {exc.strerror or exc}"
    except TrackError as exc:
        error = f"cannot record the flight: {exc}"
    finally:
        if log is not None:
            log.close()
    if metrics is None and error is None:
        error = "the formation never started"
    if log is not None and metrics is not None:
        try:
            track = leader_track(log.path)
            lag = setpoint_lag(track.setpoints_m, track.positions_m, tick_s=track.tick_s,
                               window_s=SETPOINT_LAG_WINDOW_S)
        except TrackError as exc:
            error = (error + "; " if error else "") + str(exc)
    return MavlinkRun(metrics=metrics, error=error, speedup=speedup, duration_s=duration_s,
                      wall_time_s=time.perf_counter() - wall0, setpoint_gap_warnings=warnings,
                      setpoints=setpoints, setpoint_lag=lag)


def fly_mavlink_checked(case: Case, scenario: Scenario, *, duration_s: float, speedup: float,
                        offline_metrics: dict[str, Any], progress: Callable[[str], None],
                        setpoints: SetpointForm = DEFAULT_SETPOINT_FORM, track_dir: Path | None = None) -> MavlinkRun:
    """:func:`fly_mavlink`, once more at half the speed-up if the flight had troubles, then judged
    against the case's checks and compared with the offline run's ``offline_metrics``."""
    label = f"{case.scenario}: MAVLink" + ("" if setpoints == DEFAULT_SETPOINT_FORM else f", {setpoints} setpoints")
    progress(f"{label}, {duration_s:g} s at {speedup:.3g}x")
    mav = fly_mavlink(case, scenario, duration_s=duration_s, speedup=speedup, setpoints=setpoints, track_dir=track_dir)
    if mav.troubles and speedup / 2 >= 1.0:
        progress(f"{label} again at {speedup / 2:.3g}x ({mav.trouble})")
        retry = fly_mavlink(case, scenario, duration_s=duration_s, speedup=speedup / 2, setpoints=setpoints,
                            track_dir=track_dir)
        retry.discarded = mav
        retry.wall_time_s += mav.wall_time_s
        mav = retry
    if mav.metrics is not None:
        try:
            mav.summary = summarise(mav.metrics)
            mav.verdict = check_run(group_of(case.group), scenario, mav.summary)
            mav.end_difference_m = end_difference_m(mav.metrics, offline_metrics)
        except AnalysisError as exc:
            mav.error = (mav.error + "; " if mav.error else "") + str(exc)
    return mav


def _duration(scenario: Scenario, cap_s: float | None) -> float:
    return scenario.duration_s if cap_s is None else min(scenario.duration_s, cap_s)


def run_case(case: Case, config: ReproduceConfig, *, progress: Callable[[str], None]) -> CaseRun:
    """Fly ``case`` offline (and as point masses, and over MAVLink, as ``config`` says) and check it.

    Raises:
        ReproduceError: the scenario cannot be loaded or flown offline.
    """
    group = group_of(case.group)
    try:
        scenario = load_scenario(case.scenario)
        duration = _duration(scenario, config.duration_cap_s)
        progress(f"{case.scenario}: offline, {config.model}, {duration:g} s")
        result = simulate(scenario, duration_s=duration, model=config.model)
        summary = summarise(result.metrics)
        run = CaseRun(case=case, scenario=scenario, metrics=result.metrics, summary=summary,
                      verdict=check_run(group, scenario, summary), wall_time_s=result.wall_time_s)
        if config.compare_point_mass and config.model != "point-mass":
            progress(f"{case.scenario}: offline, point-mass, {duration:g} s")
            pm = simulate(scenario, duration_s=duration, model="point-mass")
            run.point_mass = summarise(pm.metrics)
            run.point_mass_difference_m = end_difference_m(result.metrics, pm.metrics)
        if group.compare_setpoint_forms and config.model == "quadrotor":
            progress(f"{case.scenario}: offline, {config.model}, position-only setpoints, {duration:g} s")
            position = simulate(scenario, duration_s=duration, model=config.model, setpoints="position")
            run.position_form = PositionFormRun(metrics=position.metrics, summary=summarise(position.metrics),
                                                wall_time_s=position.wall_time_s)
    except (ScenarioError, SimulationError, AnalysisError) as exc:
        raise ReproduceError(f"{case.scenario}: {exc}") from None
    if config.mavlink and case.mavlink:
        mav_duration = duration if config.mavlink_duration_s is None else min(duration, config.mavlink_duration_s)
        speedup = config.speedup if config.speedup is not None else mavlink_speedup(scenario.vehicle_count)
        flight = functools.partial(fly_mavlink_checked, case, scenario, duration_s=mav_duration, speedup=speedup,
                                   offline_metrics=result.metrics, progress=progress)
        if run.position_form is None:
            run.mavlink = flight()
        else:  # both forms, each with its tlog for the lag
            with tempfile.TemporaryDirectory(prefix="gcs-reproduce-") as track_dir:
                run.mavlink = flight(track_dir=Path(track_dir))
                run.position_form = replace(run.position_form,
                                            mavlink=flight(setpoints="position", track_dir=Path(track_dir)))
    return run


def run_sweeps(config: ReproduceConfig, *, progress: Callable[[str], None]) -> Sweeps:
    """The sensitivity sweeps of :mod:`gcs.paper.sweeps`, plus the three eq. (23) readings on both swarms;
    the k4 sweeps judged."""
    wall0 = time.perf_counter()
    sweeps = Sweeps()

    def announce(scenario: Scenario) -> None:
        progress(f"sweep: {scenario.name}, {config.sweep_model}")

    try:
        runner = open_runner()  # one worker process per core: the sweeps' flights are independent
    except RunnerError as exc:
        raise ReproduceError(f"sweep: {exc}") from None
    kwargs: dict[str, Any] = dict(model=config.sweep_model, duration_s=config.sweep_duration_s, on_run=announce,
                                  runner=runner)
    try:
        for key, (printed, continuous) in SWARM_BASES.items():
            base = load_scenario(printed)
            sweeps.k4[key] = run_sweep(k4_variants(base), **kwargs)
            sweeps.k4_verdicts[key] = judge_k4_sweep(group_of(key), sweeps.k4[key])
            readings = [(float(k), with_field(base, name=f"{base.name}-{reading}", far_field=reading))
                        for k, reading in enumerate(("printed", "continuous", "linear"))]
            sweeps.far_field[key] = run_sweep(readings, **kwargs)
            sweeps.speed[key] = run_sweep(speed_variants(load_scenario(continuous)), **kwargs)
        for reading in ("printed", "continuous"):
            sweeps.fleet_size[reading] = run_sweep(fleet_size_variants(far_field=reading), **kwargs)
    except (ScenarioError, SimulationError, AnalysisError) as exc:
        raise ReproduceError(f"sweep: {exc}") from None
    finally:
        runner.close()
    sweeps.wall_time_s = time.perf_counter() - wall0
    return sweeps


def fly_reproduction(config: ReproduceConfig, *, progress: Callable[[str], None]) -> Reproduction:
    """Fly every case of :data:`~gcs.paper.claims.CASES` and, if ``config`` says so, the sweeps; judge them.

    Raises:
        ReproduceError: a scenario cannot be flown.
    """
    runs = []
    offline = mav = 0.0
    for case in CASES:
        run = run_case(case, config, progress=progress)
        offline += run.wall_time_s
        for flown in (run.mavlink, run.position_form.mavlink if run.position_form is not None else None):
            if flown is not None:
                mav += flown.wall_time_s
        runs.append(run)
    sweeps = run_sweeps(config, progress=progress) if config.sweeps else None
    return Reproduction(config=config, runs=runs, claims=judge_claims(runs), sweeps=sweeps, offline_wall_s=offline,
                        mavlink_wall_s=mav)
