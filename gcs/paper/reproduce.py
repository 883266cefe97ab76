"""Reproduce section VI of Dang & Horn and write ``docs/paper-reproduction.md`` (``gcs reproduce``).

One command (``gcs reproduce --out docs/`` or ``python -m gcs.paper.reproduce``) flies every
paper scenario offline on the full quadrotor model, again as point masses (to show the sweeps
may use them), and over MAVLink loopback, adds the scenario variants that make a failing claim
hold and runs the sensitivity sweeps (:mod:`gcs.paper.runs`); judges each run against the
paper's claims (:mod:`gcs.paper.claims`, :mod:`gcs.paper.verdicts`); draws the figures
(:mod:`gcs.paper.figures`) and writes the report (:mod:`gcs.paper.render`). Every number in the
report is computed by the run that generated it.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from gcs.cli.args import positive_float
from gcs.offline.simulate import MODELS
from gcs.paper.figures import write_case_figures
from gcs.paper.render import render
from gcs.paper.runs import (DEFAULT_OUT_DIR, MAVLINK_SPEEDUP_BUDGET, MAX_MAVLINK_SPEEDUP, ReproduceConfig,
                            ReproduceError, Reproduction, fly_reproduction)
from gcs.record import plots

DOC_NAME = "paper-reproduction.md"
FIGURES_DIR = "figures"
EXIT_USAGE = 2
EXIT_FAILED = 1


def reproduce(config: ReproduceConfig, *, progress: Callable[[str], None] = lambda message: None) -> Reproduction:
    """Fly every case of :data:`~gcs.paper.claims.CASES` and the sweeps, draw the figures and write the report.

    Returns the :class:`~gcs.paper.runs.Reproduction`; the report is at ``config.out_dir / DOC_NAME``.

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
    reproduction = fly_reproduction(config, progress=progress)
    config.out_dir.mkdir(parents=True, exist_ok=True)
    if config.figures:
        progress("figures")
        for run in reproduction.runs:
            run.figures = write_case_figures(run, config.out_dir / FIGURES_DIR / run.case.scenario)
    reproduction.total_wall_s = time.perf_counter() - wall0
    (config.out_dir / DOC_NAME).write_text(render(reproduction), encoding="utf-8")
    return reproduction


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``gcs reproduce`` and ``python -m gcs.paper.reproduce``."""
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT_DIR, metavar="DIR",
                        help=f"write DIR/{DOC_NAME} and DIR/{FIGURES_DIR}/ (default {DEFAULT_OUT_DIR}/)")
    parser.add_argument("--no-mavlink", action="store_true", help="skip the MAVLink loopback flights")
    parser.add_argument("--mavlink-duration", type=positive_float, metavar="S",
                        help="fly at most S s of formation over MAVLink (default: the full scenario)")
    parser.add_argument("--speedup", type=positive_float, metavar="X",
                        help=f"sitl-fleet speed-up (default {MAVLINK_SPEEDUP_BUDGET:g}/vehicles, at most "
                             f"{MAX_MAVLINK_SPEEDUP:g})")
    parser.add_argument("--model", choices=MODELS, default="quadrotor", help="model of the offline cases")
    parser.add_argument("--duration-cap", type=positive_float, metavar="S",
                        help="fly every case at most S s (default: each scenario's duration)")
    parser.add_argument("--no-sweeps", action="store_true", help="skip the sensitivity sweeps")
    parser.add_argument("--sweep-duration", type=positive_float, metavar="S",
                        help="fly each sweep run S s (default: each scenario's duration)")
    parser.add_argument("--no-figures", action="store_true", help="do not draw the figures")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs reproduce``."""
    parser = subparsers.add_parser("reproduce", help="reproduce the paper's section VI and write the report",
                                   description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    parser.set_defaults(handler=_run)


def config_from_args(args: argparse.Namespace, *, command: str) -> ReproduceConfig:
    """The :class:`ReproduceConfig` of parsed :func:`add_arguments` options."""
    return ReproduceConfig(out_dir=args.out, model=args.model, duration_cap_s=args.duration_cap,
                           mavlink=not args.no_mavlink, mavlink_duration_s=args.mavlink_duration,
                           speedup=args.speedup, sweeps=not args.no_sweeps, sweep_duration_s=args.sweep_duration,
                           figures=not args.no_figures, command=command)


def command_line(args: argparse.Namespace, *, prog: str = "gcs reproduce") -> str:
    """The command that reproduces ``args`` (options at their defaults left out), for the report."""
    words = [prog, "--out", f"{args.out.as_posix().rstrip('/')}/"]
    for flag, value in (("--no-mavlink", args.no_mavlink), ("--no-sweeps", args.no_sweeps),
                        ("--no-figures", args.no_figures)):
        if value:
            words.append(flag)
    for flag, value in (("--mavlink-duration", args.mavlink_duration), ("--speedup", args.speedup),
                        ("--duration-cap", args.duration_cap), ("--sweep-duration", args.sweep_duration)):
        if value is not None:
            words += [flag, f"{value:g}"]
    if args.model != "quadrotor":
        words += ["--model", args.model]
    return " ".join(words)


def _run(args: argparse.Namespace, *, prog: str = "gcs reproduce") -> int:
    command = command_line(args, prog=prog)
    wall0 = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - wall0:6.0f} s] {message}", file=sys.stderr, flush=True)

    try:
        rep = reproduce(config_from_args(args, command=command), progress=progress)
    except ReproduceError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"{prog}: error: cannot write {exc.filename or args.out}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    failing = [r.case.scenario for r in rep.runs if not r.passed]
    print(f"wrote {args.out / DOC_NAME} in {rep.total_wall_s / 60:.1f} min; "
          f"{len(rep.runs) - len(failing)} of {len(rep.runs)} scenarios pass their properties"
          + (f" (failing, as reported: {', '.join(failing)})" if failing else ""))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gcs.paper.reproduce``: the same as ``gcs reproduce``."""
    parser = argparse.ArgumentParser(prog="python -m gcs.paper.reproduce", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return _run(parser.parse_args(argv), prog="python -m gcs.paper.reproduce")


if __name__ == "__main__":
    sys.exit(main())
