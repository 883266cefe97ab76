"""Run every benchmark and write their tables into ``docs/performance.md``.

``python -m benchmarks.all [--quick] [--only physics formation ...] [--output docs/performance.md]``.
The full set takes about a quarter of an hour on two cores, most of it the real-time fleet
runs; ``--quick`` shortens every run (for a smoke test, not for figures).
"""
from __future__ import annotations

import argparse
import datetime
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from benchmarks import (autopilot_cost, fleet_scale, formation, mavlink, offline, physics, rotorpy_compare, speedup,
                        startup)
from benchmarks.common import Table, machine

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "docs" / "performance.md"
INTRO = """\
# Performance

Figures from `python -m benchmarks.all`; each table comes from one command,
`python -m benchmarks.<name>`, which prints it. The machine is shared and noisy: figures are
medians where they can be, the load average is given where other work on the machine matters
(the real-time runs), and none of these numbers is a test.
"""


def suites(quick: bool) -> dict[str, Callable[[], list[Table]]]:
    """Name -> a function measuring that benchmark's tables (shortened if ``quick``)."""
    return {
        "physics": lambda: [physics.measure(repeats=1 if quick else 5, sim_seconds=0.5 if quick else 2.0)],
        "formation": lambda: [formation.measure(repeats=1 if quick else 7)],
        "mavlink": lambda: [mavlink.measure(number=1000 if quick else 20000, round_trips=100 if quick else 2000,
                                            floor_periods=200 if quick else 5000)],
        "offline": lambda: [offline.measure(repeats=1 if quick else 3)],
        "rotorpy_compare": lambda: [rotorpy_compare.measure(sim_s=0.1 if quick else 1.0)],
        "fleet_scale": lambda: [fleet_scale.measure(counts=(10,) if quick else fleet_scale.COUNTS,
                                                    duration_s=10.0 if quick else 60.0)],
        "speedup": lambda: [speedup.measure(runs=("lockstep",) if quick else speedup.RUNS)],
        "startup": lambda: [startup.measure(repeats=3 if quick else 9)],
        "autopilot_cost": lambda: [autopilot_cost.measure(autopilot_cost.QUICK_RUNS if quick else autopilot_cost.RUNS,
                                                          window_s=2.0 if quick else autopilot_cost.DEFAULT_WINDOW_S,
                                                          repeats=1 if quick else autopilot_cost.DEFAULT_REPEATS)],
    }


def main(argv: Sequence[str] | None = None) -> int:
    available = suites(False)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs, for a smoke test")
    parser.add_argument("--only", nargs="+", choices=sorted(available), help="run these benchmarks only")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help=f"default {DEFAULT_OUTPUT}")
    args = parser.parse_args(argv)
    chosen = suites(args.quick)
    names = args.only or list(chosen)
    header = machine()
    print(header, flush=True)
    sections = []
    for name in names:
        print(f"\n== benchmarks.{name}", flush=True)
        for table in chosen[name]():
            print(table.text(), flush=True)
            sections.append(f"`python -m benchmarks.{name}`\n\n{table.markdown()}")
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    text = (f"{INTRO}\nMachine: {header}. Run {stamp}, `python -m benchmarks.all"
            f"{' --quick' if args.quick else ''}{' --only ' + ' '.join(names) if args.only else ''}`.\n\n"
            + "\n".join(sections))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text, encoding="utf-8")
    print(f"\nwrote {os.path.relpath(args.output)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
