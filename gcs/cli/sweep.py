"""Run a study (``gcs sweep SPEC.toml``): a grid or random samples of scenario variants, each an offline flight.

The study file (:mod:`gcs.study.spec`) names a base scenario and the axes to vary; the results
go to one CSV table (:mod:`gcs.study.table`), a row per flight with every metric and the
verdict, written as each flight lands, so a study that is stopped resumes where it stopped.
Flights run on one local worker process per core by default, or on a Dask cluster with
``--scheduler``; ``--plots DIR`` draws each axis against the formation's metrics.
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from gcs.cli.output import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_PROPERTY, error
from protocol.cli_types import positive_int

SWEEP_EXIT_STATUS = (f"exit status: 0 every point flew and kept its verdict; {EXIT_FAILED} a worker or the table "
                     f"failed; 2 bad usage or study file; {EXIT_PROPERTY} every point flew, but at least one broke a "
                     f"property (the table's verdict_passed and verdict_failed columns say which); "
                     f"{EXIT_INTERRUPTED} interrupted (the rows written so far stay: run it again to resume)")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs sweep``."""
    parser = subparsers.add_parser("sweep", help="run a study: many offline flights of scenario variants",
                                   description=__doc__.split("\n\n")[0], epilog=SWEEP_EXIT_STATUS)
    parser.add_argument("spec", type=Path, help="the study file (.toml, see gcs.study.spec)")
    parser.add_argument("--table", type=Path, metavar="PATH", help="write the results here (default: the study's)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, metavar="N",
                       help="local worker processes (default: one per core; 1: one flight after another)")
    where.add_argument("--scheduler", metavar="tcp://HOST:8786", help="fly on the workers of this Dask scheduler")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="draw each axis against the metrics (PNG) here")
    parser.set_defaults(handler=_sweep)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _sweep(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from gcs.record.plots import PlotError, require_matplotlib
    from gcs.study.plots import plot_study
    from gcs.study.runner import RunnerError, open_runner
    from gcs.study.spec import StudyError, load_study
    from gcs.study.study import run_study
    from gcs.study.table import TableError

    prog = "gcs sweep"
    try:
        spec = load_study(args.spec)
        if args.table is not None:
            spec = replace(spec, table=args.table)
        if args.plots is not None:
            require_matplotlib()
    except (StudyError, PlotError) as exc:
        return error(prog, exc)
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _interrupt)
    written = 0
    try:
        with open_runner(workers=args.workers, scheduler=args.scheduler) as runner:
            print(f"study {spec.source}: {len(spec.points)} points over {', '.join(spec.axes)}, model {spec.model}, "
                  f"on {runner.description}; table {spec.table}", flush=True)

            def progress(done: int, total: int) -> None:
                nonlocal written
                written = done
                if sys.stderr.isatty():
                    print(f"\r{done} / {total} points", end="", file=sys.stderr, flush=True)

            outcome = run_study(spec, runner, on_flown=progress)
    except KeyboardInterrupt:
        print(file=sys.stderr)
        return error(prog, f"interrupted: {written} of {len(spec.points)} points are in {spec.table}; "
                           "run the same command again to fly the rest", code=EXIT_INTERRUPTED)
    except (StudyError, TableError) as exc:
        return error(prog, exc)
    except RunnerError as exc:
        return error(prog, exc, code=EXIT_FAILED)
    if sys.stderr.isatty():
        print(file=sys.stderr)
    speedup = outcome.flight_time_s / outcome.wall_time_s if outcome.flown and outcome.wall_time_s > 0 else None
    print(f"flew {outcome.flown} points in {outcome.wall_time_s:.1f} s"
          + (f" ({outcome.flight_time_s:.1f} s of flights, {speedup:.2f} flights at once)" if speedup else "")
          + (f"; {outcome.already} were already in the table" if outcome.already else "")
          + f"; {outcome.failed_verdicts} of {outcome.total} broke their verdict", flush=True)
    if args.plots is not None:
        try:
            for path in plot_study(spec.table, spec.axes, args.plots):
                print(f"wrote {path}")
        except OSError as exc:
            return error(prog, f"cannot write {exc.filename or args.plots}: {exc.strerror or exc}")
    if outcome.failed_verdicts:
        return error(prog, f"{outcome.failed_verdicts} of {outcome.total} points broke a property (see the table's "
                           "verdict columns)", code=EXIT_PROPERTY)
    return 0
