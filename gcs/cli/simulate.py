"""Fly a scenario offline (``gcs simulate``): the law and the vehicles in one process, no MAVLink.

The run is :func:`gcs.offline.simulate.simulate`'s. On a terminal this module shows a
progress bar (sim time, speed); at the end it prints the metrics as a table, and
``--plot DIR`` draws the paper's figures (:mod:`gcs.record.plots`).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.cli.output import FLIGHT_EXIT_STATUS, cannot_write, error, verdict_status, write_metrics
from gcs.defaults import DEFAULT_MODEL, DEFAULT_RATE_HZ, DEFAULT_SETPOINT_FORM, MODELS, SETPOINT_FORMS
from protocol.cli_types import positive_float
from sitl_sim.defaults import DEFAULT_PHYSICS_HZ

if TYPE_CHECKING:
    from gcs.offline.simulate import SimulationResult

PROGRESS_REFRESH_S = 0.1  # of wall time between redraws of the bar


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs simulate``."""
    parser = subparsers.add_parser("simulate", help="fly a scenario offline (no MAVLink), as fast as possible",
                                   description=__doc__.split("\n\n")[0], epilog=FLIGHT_EXIT_STATUS)
    parser.add_argument("scenario", help="packaged scenario name or path of a .toml file")
    parser.add_argument("--duration", type=positive_float, metavar="S", help="seconds to fly (default: scenario's)")
    parser.add_argument("--model", choices=MODELS, default=DEFAULT_MODEL, help=f"vehicle model (default {DEFAULT_MODEL})")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH", help="write the metrics to this JSON file")
    parser.add_argument("--rate-hz", type=positive_float, default=DEFAULT_RATE_HZ,
                        help=f"control rate (default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("--physics-hz", type=positive_float, default=DEFAULT_PHYSICS_HZ,
                        help=f"quadrotor physics and control rate (default {DEFAULT_PHYSICS_HZ:g})")
    parser.add_argument("--setpoints", choices=SETPOINT_FORMS, default=DEFAULT_SETPOINT_FORM,
                        help="what the quadrotors track: position, velocity and acceleration (full), or position only, "
                             f"the paper's form, without feed-forward (default {DEFAULT_SETPOINT_FORM})")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's figures (PNG) to this directory")
    parser.set_defaults(handler=_simulate)


def summary_title(result: SimulationResult) -> str:
    """The first line of an offline run's summary."""
    m = result.metrics
    return (f"scenario {m['scenario']}: {m['vehicles']} vehicle(s), model {m['model']}, "
            f"{m['sim_time_s']:.1f} s simulated in {result.wall_time_s:.1f} s")


@contextmanager
def progress_bar(duration_s: float) -> Iterator[Callable[[float], None]]:
    """A rich progress bar of sim time and speed (sim s per wall s), redrawn at most every
    ``PROGRESS_REFRESH_S``; yields the ``on_progress`` callback that moves it."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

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


def _simulate(args: argparse.Namespace) -> int:
    from gcs.display import report
    from gcs.offline.simulate import SimulationError, simulate
    from gcs.record import plots
    from gcs.scenarios.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        if args.plot is not None:
            plots.require_matplotlib()
        duration = scenario.duration_s if args.duration is None else args.duration
        with progress_bar(duration) if sys.stdout.isatty() else nullcontext(None) as on_progress:
            result = simulate(scenario, duration_s=args.duration, model=args.model, rate_hz=args.rate_hz,
                              physics_hz=args.physics_hz, setpoints=args.setpoints, on_progress=on_progress)
    except (ScenarioError, SimulationError, plots.PlotError) as exc:
        return error("gcs simulate", exc)
    try:
        if args.metrics_json is not None:
            write_metrics(args.metrics_json, result.metrics)
        if args.plot is not None:
            plots.write_figures(result.metrics, args.plot)
    except OSError as exc:
        return cannot_write("gcs simulate", exc, args.metrics_json)
    except plots.PlotError as exc:
        return error("gcs simulate", exc)
    report.print_summary(summary_title(result), result.metrics, scenario)
    return verdict_status("gcs simulate", result.metrics)
