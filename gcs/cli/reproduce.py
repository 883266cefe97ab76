"""Reproduce section VI of Dang & Horn and write ``docs/paper-reproduction.md`` (``gcs reproduce``).

The reproduction is :func:`gcs.paper.reproduce.reproduce`'s; this module reads the options,
prints its progress on stderr and a one-line result at the end. ``python -m gcs reproduce``
is the same command.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gcs.cli.output import EXIT_FAILED, EXIT_INTERRUPTED, cannot_write, error
from gcs.defaults import (DEFAULT_MODEL, DEFAULT_OUT_DIR, DOC_NAME, FIGURES_DIR, MAVLINK_SPEEDUP_BUDGET,
                          MAX_MAVLINK_SPEEDUP, MODELS)
from protocol.cli_types import positive_float

PROG = "gcs reproduce"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs reproduce``."""
    parser = subparsers.add_parser("reproduce", help="reproduce the paper's section VI and write the report",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT_DIR, metavar="DIR",
                        help=f"write DIR/{DOC_NAME} and DIR/{FIGURES_DIR}/ (default {DEFAULT_OUT_DIR}/)")
    parser.add_argument("--no-mavlink", action="store_true", help="skip the MAVLink loopback flights")
    parser.add_argument("--mavlink-duration", type=positive_float, metavar="S",
                        help="fly at most S s of formation over MAVLink (default: the full scenario)")
    parser.add_argument("--speedup", type=positive_float, metavar="X",
                        help=f"sitl-fleet speed-up (default {MAVLINK_SPEEDUP_BUDGET:g}/vehicles, at most "
                             f"{MAX_MAVLINK_SPEEDUP:g})")
    parser.add_argument("--model", choices=MODELS, default=DEFAULT_MODEL, help="model of the offline cases")
    parser.add_argument("--duration-cap", type=positive_float, metavar="S",
                        help="fly every case at most S s (default: each scenario's duration)")
    parser.add_argument("--no-sweeps", action="store_true", help="skip the sensitivity sweeps")
    parser.add_argument("--sweep-duration", type=positive_float, metavar="S",
                        help="fly each sweep run S s (default: each scenario's duration)")
    parser.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    parser.set_defaults(handler=_reproduce)


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces ``args`` (options at their defaults left out), for the report."""
    words = [PROG, "--out", f"{args.out.as_posix().rstrip('/')}/"]
    for flag, value in (("--no-mavlink", args.no_mavlink), ("--no-sweeps", args.no_sweeps),
                        ("--no-figures", args.no_figures)):
        if value:
            words.append(flag)
    for flag, value in (("--mavlink-duration", args.mavlink_duration), ("--speedup", args.speedup),
                        ("--duration-cap", args.duration_cap), ("--sweep-duration", args.sweep_duration)):
        if value is not None:
            words += [flag, f"{value:g}"]
    if args.model != DEFAULT_MODEL:
        words += ["--model", args.model]
    return " ".join(words)


def _reproduce(args: argparse.Namespace) -> int:
    from gcs.paper.reproduce import ReproduceConfig, ReproduceError, reproduce
    from gcs.paper.runs import ReproduceInterrupted

    wall0 = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - wall0:6.0f} s] {message}", file=sys.stderr, flush=True)

    try:
        config = ReproduceConfig(out_dir=args.out, model=args.model, duration_cap_s=args.duration_cap,
                                 mavlink=not args.no_mavlink, mavlink_duration_s=args.mavlink_duration,
                                 speedup=args.speedup, sweeps=not args.no_sweeps,
                                 sweep_duration_s=args.sweep_duration, figures=not args.no_figures,
                                 command=command_line(args))
        rep = reproduce(config, progress=progress)
    except ReproduceError as exc:
        return error(PROG, exc)
    except ReproduceInterrupted as exc:
        print(f"{PROG}: {exc}; nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        return cannot_write(PROG, exc, args.out, code=EXIT_FAILED)
    failing = [r.case.scenario for r in rep.runs if not r.passed]
    print(f"wrote {args.out / DOC_NAME} in {rep.total_wall_s / 60:.1f} min; "
          f"{len(rep.runs) - len(failing)} of {len(rep.runs)} scenarios pass their properties"
          + (f" (failing, as reported: {', '.join(failing)})" if failing else ""))
    return 0
