"""Offline run of a scenario: the formation law and the vehicles in one process, no MAVLink.

Each control tick (20 Hz by default, the period the MAVLink ground station uses) evaluates
the law (13)/(24) on the measured fleet state, steps the reference point masses
(:mod:`gcs.formation.reference`) and hands the setpoints to the plant, as fast as the CPU allows:

* ``point-mass``: the plant is the reference itself, model (1) exactly;
* ``quadrotor``: :class:`sitl_sim.sim.QuadrotorFleet`, the model (32)-(35) under the
  backstepping loops (36)-(43), tracking the setpoints with feed-forward.

Start state: planar (swarm) scenarios start with every vehicle hovering at (x0, y0, z_d),
which is what a MAVLink flight looks like once the vehicles have taken off and the
formation starts; a 3-D scenario (case 1) starts at rest at its initial positions. The
formation starts at t = 0, the time origin of the target and obstacle models.

On a terminal the CLI shows a progress bar (sim time, speed); at the end it prints the
metrics as a table, and ``--plot DIR`` draws the paper's figures (:mod:`gcs.record.plots`).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from gcs.record import plots
from gcs.display import report
from gcs.cli.args import positive_float
from gcs.formation.controller import DEFAULT_RATE_HZ, FormationController
from gcs.record.metrics import MetricsRecorder, scenario_fields
from gcs.formation.reference import Setpoints
from gcs.scenarios.scenario import Scenario, ScenarioError, load_scenario
from sitl_sim.sim import DEFAULT_PHYSICS_HZ

Model = Literal["point-mass", "quadrotor"]
MODELS: tuple[str, ...] = ("point-mass", "quadrotor")
DEFAULT_MODEL: Model = "quadrotor"
PROGRESS_INTERVAL_S = 1.0  # of sim time between progress reports
PROGRESS_REFRESH_S = 0.1  # of wall time between redraws of the bar


class SimulationError(RuntimeError):
    """An offline run cannot be set up (bad settings, missing vehicle model)."""


class _Plant(Protocol):
    pos_m: np.ndarray
    vel_mps: np.ndarray
    tilt_rad: np.ndarray | None

    def track(self, setpoints: Setpoints, dt_s: float) -> None: ...


class _PointMassPlant:
    """Model (1): the vehicle is exactly where its reference is."""

    def __init__(self, pos_m: np.ndarray) -> None:
        self.pos_m = np.array(pos_m, dtype=float)
        self.vel_mps = np.zeros_like(self.pos_m)
        self.tilt_rad: np.ndarray | None = None

    def track(self, setpoints: Setpoints, dt_s: float) -> None:
        self.pos_m = setpoints.pos_m
        self.vel_mps = setpoints.vel_mps


class _QuadrotorPlant:
    """The lead's quadrotor fleet, tracking position, velocity and acceleration setpoints."""

    def __init__(self, pos_m: np.ndarray, physics_hz: float) -> None:
        try:
            from sitl_sim.control import Reference
            from sitl_sim.sim import QuadrotorFleet, hover_state
        except ImportError as exc:
            raise SimulationError(f"model 'quadrotor' needs sitl_sim.sim: {exc}") from None
        self._reference = Reference
        try:
            self._fleet = QuadrotorFleet(hover_state(pos_m), physics_hz=physics_hz)
        except ValueError as exc:
            raise SimulationError(str(exc)) from None

    @property
    def pos_m(self) -> np.ndarray:
        return self._fleet.pos_m

    @property
    def vel_mps(self) -> np.ndarray:
        return self._fleet.vel_mps

    @property
    def tilt_rad(self) -> np.ndarray:
        return self._fleet.tilt_rad

    def track(self, setpoints: Setpoints, dt_s: float) -> None:
        self._fleet.reference = self._reference(pos_m=setpoints.pos_m, vel_mps=setpoints.vel_mps,
                                                acc_mps2=setpoints.acc_mps2)
        self._fleet.advance(dt_s)


@dataclass(frozen=True, kw_only=True)
class SimulationResult:
    """Metrics (JSON-able, see :mod:`gcs.record.metrics`) and the wall-clock time of the run."""

    metrics: dict[str, Any]
    wall_time_s: float


def start_positions_m(scenario: Scenario) -> np.ndarray:
    """Where the offline run starts: (x0, y0, z_d) if planar, else the initial positions."""
    pos = np.array(scenario.initial_positions_m, dtype=float)
    if scenario.planar:
        pos[:, 2] = scenario.z_d_m
    return pos


def simulate(scenario: Scenario, *, duration_s: float | None = None, model: Model = DEFAULT_MODEL,
             rate_hz: float = DEFAULT_RATE_HZ, physics_hz: float = DEFAULT_PHYSICS_HZ,
             on_progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Fly ``scenario`` offline for ``duration_s`` (default: the scenario's) at ``rate_hz``.

    ``physics_hz`` is the quadrotor model's step rate (``sitl-fleet``'s default, 400 Hz);
    ``on_progress(t_s)`` is called about every ``PROGRESS_INTERVAL_S`` of sim time.

    Raises:
        SimulationError: a non-positive duration or rate, an unknown model, or a physics rate
            too slow for the backstepping gains.
    """
    duration = scenario.duration_s if duration_s is None else duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise SimulationError(f"rate must be a positive number of hertz, got {rate_hz!r}")
    if model not in MODELS:
        raise SimulationError(f"unknown model {model!r}; choose {' or '.join(MODELS)}")

    start = start_positions_m(scenario)
    plant: _Plant = _PointMassPlant(start) if model == "point-mass" else _QuadrotorPlant(start, physics_hz)
    n = scenario.vehicle_count
    active = np.ones(n, dtype=bool)  # no vehicle is ever lost offline
    controller = FormationController(scenario, rate_hz=rate_hz)
    controller.start(0.0, plant.pos_m, plant.vel_mps)
    recorder = MetricsRecorder(scenario=scenario.name, vehicles=n, z_d_m=scenario.z_d_m)
    dt = controller.dt_s
    ticks = max(1, round(duration * rate_hz))
    progress_every = max(1, round(PROGRESS_INTERVAL_S * rate_hz))

    wall_start = time.perf_counter()
    for k in range(ticks + 1):
        t = k * dt
        pos, vel = np.array(plant.pos_m), np.array(plant.vel_mps)
        recorder.count_telemetry(n)
        recorder.record(t, pos, target_pos_m=controller.target_pos_m(t), leader=scenario.leader,
                        tilt_rad=plant.tilt_rad, obstacle_pos_m=controller.obstacle_pos_m(t))
        if on_progress is not None and k % progress_every == 0:
            on_progress(t)
        if k == ticks:
            break
        setpoints = controller.tick(t, pos, vel, active)
        recorder.count_setpoints(n)
        plant.track(setpoints, dt)
    wall = time.perf_counter() - wall_start

    metrics = recorder.result()
    metrics.update(model=model, rate_hz=rate_hz, **scenario_fields(scenario))
    return SimulationResult(metrics=metrics, wall_time_s=wall)


def summary_title(result: SimulationResult) -> str:
    """The first line of an offline run's summary."""
    m = result.metrics
    return (f"scenario {m['scenario']}: {m['vehicles']} vehicle(s), model {m['model']}, "
            f"{m['sim_time_s']:.1f} s simulated in {result.wall_time_s:.1f} s")


@contextmanager
def progress_bar(duration_s: float) -> Iterator[Callable[[float], None]]:
    """A rich progress bar of sim time and speed (sim s per wall s), redrawn at most every
    ``PROGRESS_REFRESH_S``; yields the ``on_progress`` callback that moves it."""
    progress = Progress(TextColumn("[bold]simulating"), BarColumn(),
                        TextColumn("{task.completed:7.1f} / {task.total:g} s  {task.fields[speed]}"),
                        TimeRemainingColumn(), auto_refresh=False, transient=True)
    task = progress.add_task("simulate", total=duration_s, speed="")
    wall0 = time.perf_counter()
    last = -math.inf

    def update(t_s: float) -> None:
        nonlocal last
        now = time.perf_counter()
        if now - last >= PROGRESS_REFRESH_S:
            speed = f"{t_s / (now - wall0):.0f}x real time" if now > wall0 and t_s > 0 else ""
            progress.update(task, completed=t_s, speed=speed)
            progress.refresh()
            last = now

    with progress:
        yield update


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs simulate``."""
    parser = subparsers.add_parser("simulate", help="fly a scenario offline (no MAVLink), as fast as possible",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", help="packaged scenario name or path of a .toml file")
    parser.add_argument("--duration", type=positive_float, metavar="S", help="seconds to fly (default: scenario's)")
    parser.add_argument("--model", choices=MODELS, default=DEFAULT_MODEL, help=f"vehicle model (default {DEFAULT_MODEL})")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH", help="write the metrics to this JSON file")
    parser.add_argument("--rate-hz", type=positive_float, default=DEFAULT_RATE_HZ,
                        help=f"control rate (default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("--physics-hz", type=positive_float, default=DEFAULT_PHYSICS_HZ,
                        help=f"quadrotor physics and control rate (default {DEFAULT_PHYSICS_HZ:g})")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's figures (PNG) to this directory")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
        if args.plot is not None:
            plots.require_matplotlib()
        duration = scenario.duration_s if args.duration is None else args.duration
        with progress_bar(duration) if sys.stdout.isatty() else nullcontext(None) as on_progress:
            result = simulate(scenario, duration_s=args.duration, model=args.model, rate_hz=args.rate_hz,
                              physics_hz=args.physics_hz, on_progress=on_progress)
    except (ScenarioError, SimulationError, plots.PlotError) as exc:
        print(f"gcs simulate: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.metrics_json is not None:
            args.metrics_json.write_text(json.dumps(result.metrics, indent=1) + "\n", encoding="utf-8")
        if args.plot is not None:
            plots.write_figures(result.metrics, args.plot)
    except OSError as exc:
        print(f"gcs simulate: error: cannot write {exc.filename or args.metrics_json}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except plots.PlotError as exc:
        print(f"gcs simulate: error: {exc}", file=sys.stderr)
        return 2
    report.print_summary(summary_title(result), result.metrics, scenario)
    return 0
