"""The ``gcs`` command line: one module per subcommand, each registering its own parser.

A subcommand module provides ``add_parser(subparsers)``, which adds its parser and sets
``handler``, a function of the parsed arguments returning the exit code. Add it to
:data:`SUBCOMMANDS` to make it available. Building the parser loads no library module: each
handler imports what it runs, so ``gcs --help`` is quick (``python -m benchmarks.startup``).
"""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

from gcs.cli import demo, plot, replay, reproduce, run, scenarios, simulate, sweep
from protocol.cli_types import OneLineParser

SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    scenarios.add_list_parser,
    scenarios.add_generate_parser,
    simulate.add_parser,
    run.add_parser,
    demo.add_parser,
    replay.add_parser,
    plot.add_parser,
    reproduce.add_parser,
    sweep.add_parser,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``gcs`` parser with every subcommand of :data:`SUBCOMMANDS`."""
    parser = OneLineParser(prog="gcs", description="Ground station for leader-follower potential-field "
                                                   "UAV formations (Dang & Horn).")
    subparsers = parser.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    for register in SUBCOMMANDS:
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``gcs`` command line; returns the exit code."""
    args = build_parser().parse_args(argv)
    return args.handler(args)
