"""The ``gcs`` command line: one subcommand per module, each registering its own parser.

A subcommand module provides ``add_parser(subparsers)``, which adds its parser and sets
``handler``, a function of the parsed arguments returning the exit code. Add it to
:data:`SUBCOMMANDS` to make it available.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from gcs.flight import demo
from gcs.cli import plot as plot_command
from gcs.flight import replay
from gcs.paper import reproduce
from gcs.flight import run
from gcs.scenarios import scenario
from gcs.offline import simulate
from gcs.scenarios.scenario import ScenarioError, list_scenarios

USAGE_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that reports bad input in one line (usage stays on ``--help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message}\n")


def add_scenarios_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs scenarios``."""
    parser = subparsers.add_parser("scenarios", help="list the packaged scenarios",
                                   description="List the packaged scenarios with their descriptions.")
    parser.set_defaults(handler=_list_scenarios)


def _list_scenarios(args: argparse.Namespace) -> int:
    try:
        entries = list_scenarios()
    except ScenarioError as exc:
        print(f"gcs scenarios: error: {exc}", file=sys.stderr)
        return USAGE_ERROR
    width = max((len(name) for name, _ in entries), default=0)
    for name, description in entries:
        print(f"{name:<{width}}  {description}")
    return 0


SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    add_scenarios_parser,
    scenario.add_parser,
    simulate.add_parser,
    run.add_parser,
    demo.add_parser,
    replay.add_parser,
    plot_command.add_parser,
    reproduce.add_parser,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``gcs`` parser with every subcommand of :data:`SUBCOMMANDS`."""
    parser = _Parser(prog="gcs", description="Ground station for leader-follower potential-field "
                                             "UAV formations (Dang & Horn).")
    subparsers = parser.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    for register in SUBCOMMANDS:
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``gcs`` command line; returns the exit code."""
    args = build_parser().parse_args(argv)
    return args.handler(args)
