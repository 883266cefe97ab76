"""Recompute a flight from its ``.tlog`` (``gcs replay``): the dashboard, or the metrics JSON.

The replay is :func:`gcs.flight.replay.replay`'s. Scenario: the one the log names, or
``--scenario``. Without ``--metrics-json``, on a terminal, the dashboard plays the flight at
its recorded pace (``--speed`` times faster); a damaged log is replayed up to the damage.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.cli.output import cannot_write, error, write_metrics
from gcs.defaults import DEFAULT_REPLAY_SPEED
from protocol.cli_types import positive_float


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs replay``."""
    parser = subparsers.add_parser("replay", help="recompute a flight's dashboard or metrics from its .tlog",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("tlog", type=Path, help="a .tlog written by gcs run --tlog")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH",
                        help="write the recomputed metrics to this JSON file (no dashboard)")
    parser.add_argument("--scenario", help="packaged scenario name or .toml path (default: the one the log names)")
    parser.add_argument("--speed", type=positive_float, default=DEFAULT_REPLAY_SPEED,
                        help=f"dashboard: play this many times faster than recorded (default {DEFAULT_REPLAY_SPEED:g})")
    parser.add_argument("--no-dashboard", action="store_true", help="no dashboard, replay as fast as possible")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's figures (PNG) to this directory")
    parser.set_defaults(handler=_replay)


def _replay(args: argparse.Namespace) -> int:
    import asyncio

    from gcs.display import report
    from gcs.display.dashboard import Dashboard
    from gcs.flight.replay import ReplayError, replay, scenario_of
    from gcs.record import plots
    from protocol.tlog import TlogError

    try:
        if args.plot is not None:
            plots.require_matplotlib()
        scenario = scenario_of(args.tlog, args.scenario)
        show = args.metrics_json is None and not args.no_dashboard and sys.stdout.isatty()
        # The dashboard's rates are measured against the recorded wall clock.
        follow = (lambda status, clock: Dashboard(clock=clock).follow(status)) if show else None
        result = asyncio.run(replay(args.tlog, scenario, follow=follow, speed=args.speed))
        if result.metrics is None:
            raise ReplayError(f"{args.tlog}: no formation tick recorded"
                              + (f" before the damage ({result.damage})" if result.damage else ""))
        if args.metrics_json is not None:
            write_metrics(args.metrics_json, result.metrics)
        if args.plot is not None:
            plots.write_figures(result.metrics, args.plot)
    except (ReplayError, TlogError, plots.PlotError) as exc:
        return error("gcs replay", exc)
    except OSError as exc:
        return cannot_write("gcs replay", exc, args.metrics_json)
    m = result.metrics
    report.print_summary(f"replay of {args.tlog}: scenario {m['scenario']}, {m['vehicles']} vehicle(s) "
                         f"({', '.join(sorted(set(m['autopilots'])))}), {m['sim_time_s']:.1f} s of formation "
                         f"from {result.records} records", m, result.scenario, extra_rows=report.mavlink_rows(m))
    if result.damage is not None:
        print(f"gcs replay: {result.damage}; replayed up to there", file=sys.stderr)
    return 0
