"""Run the benchmarks and write their sections of ``docs/performance.md``.

``python -m benchmarks.all [--quick] [--only physics formation ...] [--output
docs/performance.md]``. Each section is one command, ``python -m benchmarks.<name> [options]``,
which prints the same tables; the section names that command, when it ran and on what machine
under what load. The sections run are spliced into the existing file (after each one, so an
interrupted run keeps what it measured); the others are kept as they were. The full set takes
about half an hour on two quiet cores (twice that when others load them), most of it the
real-time fleet runs and the repeated flights of ``benchmarks.speedup``; ``--quick`` shortens
every run (for a smoke test, not for figures).
"""
from __future__ import annotations

import argparse
import datetime
import importlib
import os
import re
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmarks import autopilot_cost
from benchmarks.common import Table, load_average, machine

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "docs" / "performance.md"
INTRO = """\
# Performance

Written by `python -m benchmarks.all`; each section comes from the command that opens it,
which prints the same tables, and says when it ran, on what machine and under what load. The
machine is shared and noisy: figures are medians where they can be, the load average is
given because other work on the machine matters (most of all to the real-time runs), and
none of these numbers is a test.
"""
# The line that opens a section: the benchmark's command (the rest of the line: when, where, how loaded).
SECTION_START = re.compile(r"^`python -m benchmarks\.(?P<name>\w+)[^`]*`", re.MULTILINE)

# Name -> (options of the full run, options of --quick), in the order of the file.
SUITES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "physics": ((), ("--repeats", "1", "--sim-seconds", "0.5")),
    "formation": ((), ("--repeats", "1")),
    "mavlink": ((), ("--number", "1000", "--round-trips", "100", "--floor-periods", "200")),
    "offline": ((), ("--repeats", "1")),
    "rotorpy_compare": ((), ("--sim-seconds", "0.1")),
    "fleet_scale": ((), ("--counts", "10", "--duration", "10")),
    "shared_link": ((), ("--count", "10", "--counts", "10", "--duration", "10", "--lockstep-duration", "20")),
    "scale": ((), ("--counts", "10", "--duration", "10")),
    # The README's target flight (lock-step, lead 50 ms, busy poll), the same without busy polling, a paced
    # flight too fast for the law and the paced reference, each flown twice.
    "speedup": (("--runs", "lockstep:0.05+poll", "lockstep:0.05", "40", "20", "--repeat", "2"),
                ("--runs", "lockstep")),
    "startup": ((), ("--repeats", "3")),
    "sweep": ((), ("--repeats", "1")),
    "autopilot_cost": ((), ("--runs", *autopilot_cost.QUICK_RUNS, "--window", "2", "--repeats", "1")),
}


def command(name: str, options: Sequence[str]) -> str:
    """The shell command that measures benchmark ``name`` with ``options``."""
    return shlex.join(["python", "-m", f"benchmarks.{name}", *options])


def measure(name: str, options: Sequence[str]) -> list[Table]:
    """Benchmark ``name``'s tables, measured as its own command with ``options`` would."""
    module = importlib.import_module(f"benchmarks.{name}")
    parser = argparse.ArgumentParser(prog=f"benchmarks.{name}")
    module.add_arguments(parser)
    return module.tables(parser.parse_args(list(options)))


def section(name: str, options: Sequence[str], tables: Sequence[Table], *, ran: str, stamp: str, header: str,
            load: str) -> str:
    """One section of the file: the command, when and where it ran, its tables."""
    head = (f"`{command(name, options)}`: run {stamp} by `{ran}`; {header}; "
            f"load average (1, 5, 15 min) {load} at the start.")
    return "\n".join([head, "", *(table.markdown() for table in tables)])


def sections_of(text: str) -> dict[str, str]:
    """The sections of a file this tool wrote, by benchmark name, in the file's order."""
    starts = list(SECTION_START.finditer(text))
    ends = [m.start() for m in starts[1:]] + [len(text)]
    return {m["name"]: text[m.start():end].rstrip("\n") + "\n" for m, end in zip(starts, ends)}


def splice(existing: str, new: dict[str, str]) -> str:
    """``existing`` with the ``new`` sections in place of theirs (the others kept), in :data:`SUITES` order."""
    sections = {name: text for name, text in sections_of(existing).items() if name in SUITES}
    sections.update(new)
    return "\n".join([INTRO, *(sections[name] for name in SUITES if name in sections)])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs, for a smoke test")
    parser.add_argument("--only", nargs="+", choices=list(SUITES), help="run these benchmarks only")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help=f"default {DEFAULT_OUTPUT}")
    args = parser.parse_args(argv)
    names = args.only or list(SUITES)
    ran = shlex.join(["python", "-m", "benchmarks.all", *(argv if argv is not None else sys.argv[1:])])
    header = machine()
    print(header, flush=True)
    existing = args.output.read_text(encoding="utf-8") if args.output.exists() else ""
    new = {}
    for name in names:
        options = SUITES[name][1 if args.quick else 0]
        print(f"\n== {command(name, options)}", flush=True)
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        load = load_average()
        tables = measure(name, options)
        for table in tables:
            print(table.text(), flush=True)
        new[name] = section(name, options, tables, ran=ran, stamp=stamp, header=header, load=load)
        # Written after every section, so that an interrupted run keeps what it measured.
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(splice(existing, new), encoding="utf-8")
    print(f"\nwrote {os.path.relpath(args.output)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
