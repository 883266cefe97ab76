"""``gcs scenarios`` (the packaged scenarios) and ``gcs scenario grid`` (a generated scenario file)."""
from __future__ import annotations

import argparse
import sys

from gcs.cli.output import error
from gcs.defaults import DEFAULT_GRID_DURATION_S, DEFAULT_GRID_SPACING_M


def add_list_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs scenarios``."""
    parser = subparsers.add_parser("scenarios", help="list the packaged scenarios",
                                   description="List the packaged scenarios with their descriptions.")
    parser.set_defaults(handler=_list_scenarios)


def add_generate_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs scenario``: write a generated scenario file to stdout."""
    parser = subparsers.add_parser("scenario", help="generate a scenario file (e.g. a grid of N vehicles)",
                                   description="Write a generated scenario as TOML to stdout.")
    kinds = parser.add_subparsers(dest="kind", required=True, metavar="KIND")
    grid = kinds.add_parser("grid", help="N vehicles on a square grid following a moving target",
                            description="A scenario file (TOML text) with COUNT vehicles on a square grid, "
                                        "SPACING apart.")
    grid.add_argument("--count", type=int, required=True, help="number of vehicles")
    grid.add_argument("--spacing", type=float, default=DEFAULT_GRID_SPACING_M,
                      help=f"grid spacing, m (default {DEFAULT_GRID_SPACING_M:g})")
    grid.add_argument("--duration", type=float, default=DEFAULT_GRID_DURATION_S,
                      help=f"formation time, s (default {DEFAULT_GRID_DURATION_S:g})")
    grid.set_defaults(handler=_write_grid)


def _list_scenarios(args: argparse.Namespace) -> int:
    from gcs.scenarios.scenario import ScenarioError, list_scenarios

    try:
        entries = list_scenarios()
    except ScenarioError as exc:
        return error("gcs scenarios", exc)
    width = max((len(name) for name, _ in entries), default=0)
    for name, description in entries:
        print(f"{name:<{width}}  {description}")
    return 0


def _write_grid(args: argparse.Namespace) -> int:
    from gcs.scenarios.grid import grid_scenario_toml
    from gcs.scenarios.scenario import ScenarioError

    try:
        text = grid_scenario_toml(count=args.count, spacing_m=args.spacing, duration_s=args.duration)
    except ScenarioError as exc:
        return error("gcs scenario", exc)
    sys.stdout.write(text)
    return 0
