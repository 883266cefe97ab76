"""What ``gcs run`` and ``gcs demo`` share: their flight options, and writing and printing a flight's results."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.cli.output import EXIT_FAILED, EXIT_INTERRUPTED, cannot_write, error, verdict_status, write_metrics
from gcs.defaults import DEFAULT_RATE_HZ, DEFAULT_SETPOINT_FORM, SETPOINT_FORMS
from protocol.cli_types import positive_float, signing_key
from protocol.defaults import GCS_SYSTEM_ID

if TYPE_CHECKING:
    from gcs.flight.flight_log import FlightLog
    from gcs.flight.run import Display, RunResult
    from gcs.scenarios.scenario import Scenario


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """The options ``gcs run`` and ``gcs demo`` share."""
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="formation time to fly, s (default: the scenario's)")
    parser.add_argument("--metrics-json", type=Path, metavar="PATH", help="write the metrics to this JSON file")
    parser.add_argument("--no-dashboard", action="store_true",
                        help="no live display (default: the dashboard on a terminal, status lines otherwise)")
    parser.add_argument("--tlog", type=Path, metavar="PATH",
                        help="record every MAVLink packet sent and received to this .tlog (for gcs replay, "
                             "mavlogdump.py, MAVExplorer)")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's figures (PNG) to this directory")
    parser.add_argument("--rate-hz", type=positive_float, default=DEFAULT_RATE_HZ,
                        help=f"formation and setpoint rate, Hz of vehicle time (default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("--setpoints", choices=SETPOINT_FORMS, default=DEFAULT_SETPOINT_FORM,
                        help="what each formation setpoint carries: position, velocity and acceleration (full), or "
                             "position only, the paper's form: the autopilot regulates to it without feed-forward "
                             f"(default {DEFAULT_SETPOINT_FORM})")
    parser.add_argument("--signing-key", type=signing_key, metavar="KEY",
                        help="MAVLink 2 signing: 64 hex digits, a file holding them (keeps the key out of the process "
                             "list) or a passphrase (SHA-256, as MAVProxy); sign everything sent, accept only signed "
                             "packets")


def run_title(result: RunResult) -> str:
    """The first line of a MAVLink run's summary (it has metrics)."""
    m = result.metrics
    assert m is not None
    return (f"scenario {m['scenario']}: {m['vehicles']} vehicle(s) over MAVLink "
            f"({', '.join(sorted(set(m['autopilots'])))}), {m['sim_time_s']:.1f} s of formation in "
            f"{result.wall_time_s:.1f} s wall time{' (interrupted)' if result.interrupted else ''}")


def choose_display(dashboard: bool) -> Display | None:
    """The dashboard on a terminal, status lines on anything else, nothing without ``dashboard``."""
    if not dashboard:
        return None
    from gcs.display.dashboard import Dashboard, StatusLines

    return Dashboard() if sys.stdout.isatty() else StatusLines()


def fly_and_report(prog: str, scenario: Scenario, fly: Callable[[Display | None, FlightLog | None], RunResult],
                   args: argparse.Namespace, *, gcs_system_id: int = GCS_SYSTEM_ID) -> int:
    """Run ``fly(display, log)`` with the options of :func:`add_flight_arguments`: write the metrics,
    the tlog and the figures, print the summary or one error line; the exit code."""
    from gcs.display import report
    from gcs.flight.flight_log import FlightLog
    from gcs.flight.run import FlightFailed
    from gcs.record import plots
    from protocol.tlog import TlogError

    if args.plot is not None:
        try:
            plots.require_matplotlib()
        except plots.PlotError as exc:
            return error(prog, exc)
    try:
        log = FlightLog(args.tlog, system_id=gcs_system_id) if args.tlog is not None else None
    except TlogError as exc:
        return error(prog, exc)
    failure: FlightFailed | None = None
    result: RunResult | None = None
    try:
        result = fly(choose_display(not args.no_dashboard), log)
        metrics = result.metrics
    except FlightFailed as exc:
        failure, metrics = exc, exc.metrics
    finally:
        if log is not None:
            log.close()
    if metrics is not None:
        try:
            if args.metrics_json is not None:
                write_metrics(args.metrics_json, metrics)
            if args.plot is not None:
                plots.write_figures(metrics, args.plot)
        except OSError as exc:
            return cannot_write(prog, exc, args.metrics_json, code=EXIT_FAILED)
        except plots.PlotError as exc:
            return error(prog, exc, code=EXIT_FAILED)
    if failure is not None:
        return error(prog, failure, code=EXIT_FAILED)
    assert result is not None
    if result.metrics is None:
        print(f"scenario {scenario.name}: the formation did not start")
    else:
        report.print_summary(run_title(result), result.metrics, scenario,
                             extra_rows=report.mavlink_rows(result.metrics))
    if log is not None:
        if log.error is not None:
            return error(prog, log.error, code=EXIT_FAILED)
        print(f"tlog: {log.path} ({log.tlog.rx_packets} packets received, {log.tlog.tx_packets} sent)")
    if result.interrupted:
        print(f"{prog}: interrupted; vehicles landed", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0 if result.metrics is None else verdict_status(prog, result.metrics)
