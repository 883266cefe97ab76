"""Command-line start-up: median wall time of ``gcs --help`` and ``sitl-fleet --help``.

``python -m benchmarks.startup``. Each figure is the median of several runs of the installed
console script (the one beside this Python), from process start to exit: the interpreter, the
imports of the parser modules, building the parser and printing the help. Building a parser
loads no library module (no numba, numpy, pymavlink or asyncio), so the figure stays near the
interpreter's own start-up.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from benchmarks.common import Table, median_of, run_cli

COMMANDS = ("gcs", "sitl-fleet")
BUDGET_S = 0.5  # the goal for each --help


def _argv(command: str) -> list[str]:
    """The console script beside this interpreter, else ``python -m`` of its package."""
    script = Path(sys.executable).parent / command
    if script.exists():
        return [str(script), "--help"]
    return [sys.executable, "-m", {"gcs": "gcs", "sitl-fleet": "sitl_sim"}[command], "--help"]


def help_wall_time_s(command: str, repeats: int) -> float:
    """Median wall time of ``command --help`` over ``repeats`` runs, s."""
    argv = _argv(command)

    def once() -> float:
        start = time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, check=True, timeout=60)
        return time.perf_counter() - start
    return median_of(repeats, once)


def interpreter_wall_time_s(repeats: int) -> float:
    """Median wall time of ``python -c pass``, s: the floor under every command."""
    def once() -> float:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True, timeout=60)
        return time.perf_counter() - start
    return median_of(repeats, once)


def measure(repeats: int = 9) -> Table:
    table = Table("Command-line start-up (--help, wall time from process start to exit)",
                  ["command", "median", f"within {BUDGET_S:g} s"])
    for command in COMMANDS:
        wall = help_wall_time_s(command, repeats)
        table.rows.append([f"{command} --help", f"{wall * 1e3:.0f} ms", "yes" if wall < BUDGET_S else "no"])
    table.rows.append(["python -c pass", f"{interpreter_wall_time_s(repeats) * 1e3:.0f} ms", "—"])
    table.notes.append(f"median of {repeats} runs each")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--repeats", type=int, default=9)


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.repeats)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
