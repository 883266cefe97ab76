"""Fly a scenario against a simulated fleet in about a minute (``gcs demo``).

The demo is :func:`gcs.flight.demo.fly_demo`'s: a ``sitl-fleet`` subprocess sped up so that
the formation takes about a minute, flown with ``gcs run``'s flight in this process. This
module reads the options (those of ``gcs run``'s flight, plus more for ``sitl-fleet``) and
reports as ``gcs run`` does.
"""
from __future__ import annotations

import argparse
import shlex
import sys

from gcs.cli.flight import add_flight_arguments, fly_and_report
from gcs.cli.output import EXIT_INTERRUPTED, FLIGHT_EXIT_STATUS, error
from gcs.defaults import DEMO_WALL_TIME_S
from protocol.cli_types import positive_float

DEFAULT_SCENARIO = "paper-three-continuous"
DEFAULT_AUTOPILOT = "px4"
AUTOPILOTS = ("px4", "ardupilot")
# The sitl-fleet options gcs demo sets itself, refused in --sitl-args.
MANAGED_SITL_OPTIONS = frozenset({"--scenario", "--count", "--speedup", "--autopilot", "--base-port", "--sysid-base",
                                  "--signing-key", "--parent-pid"})


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs demo``."""
    parser = subparsers.add_parser("demo", help="fly a scenario against a sped-up sitl-fleet in about a minute",
                                   description=__doc__.split("\n\n")[0], epilog=FLIGHT_EXIT_STATUS)
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help=f"packaged scenario name or path of a .toml file (default {DEFAULT_SCENARIO})")
    parser.add_argument("--speedup", type=positive_float, metavar="S",
                        help=f"sim time / wall time (default: the flight in about {DEMO_WALL_TIME_S:g} s)")
    parser.add_argument("--autopilot", choices=AUTOPILOTS, default=DEFAULT_AUTOPILOT,
                        help=f"autopilot personality of the simulated vehicles (default {DEFAULT_AUTOPILOT})")
    parser.add_argument("--sitl-args", type=_sitl_args, default=(), metavar="'ARGS'",
                        help="more options for sitl-fleet, quoted as one: --sitl-args='--loss 20%% --latency 100 "
                             "--kill 2@+120' (see sitl-fleet --help)")
    add_flight_arguments(parser)
    parser.set_defaults(handler=_demo)


def _sitl_args(text: str) -> tuple[str, ...]:
    try:
        args = tuple(shlex.split(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"cannot split {text!r}: {exc}") from None
    for arg in args:
        if arg.split("=")[0] in MANAGED_SITL_OPTIONS:
            raise argparse.ArgumentTypeError(f"{arg.split('=')[0]} is set by gcs demo itself (see gcs demo --help)")
    return args


def _demo(args: argparse.Namespace) -> int:
    import asyncio

    from gcs.flight.demo import demo_speedup, fly_demo
    from gcs.flight.flight_log import FlightLog
    from gcs.flight.run import Display, RunResult
    from gcs.scenarios.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        return error("gcs demo", exc)
    speedup = args.speedup if args.speedup is not None else demo_speedup(scenario, args.duration)

    def fly(display: Display | None, log: FlightLog | None) -> RunResult:
        return asyncio.run(fly_demo(scenario, args.scenario, speedup=speedup, autopilot=args.autopilot,
                                    duration_s=args.duration, rate_hz=args.rate_hz, display=display, log=log,
                                    signing_key=args.signing_key, sitl_args=args.sitl_args,
                                    setpoints=args.setpoints))

    try:
        return fly_and_report("gcs demo", scenario, fly, args)
    except asyncio.CancelledError:
        print("gcs demo: interrupted while starting sitl-fleet", file=sys.stderr)
        return EXIT_INTERRUPTED
