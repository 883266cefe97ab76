"""Studies: ``gcs sweep`` of the same study one flight after another and on local worker processes.

``python -m benchmarks.sweep``. Times the whole command (start-up, the worker pool's start
and every flight) for ``--workers 1`` and for each ``--workers N`` asked, each run into a
fresh table, interleaved and repeated; the speed-up is the median one-after-another time
over the median parallel time. The study: paper-three as point masses, 300 s, k4 of eq. (23)
and the target speed on a 4 x 4 grid (16 flights).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from benchmarks.common import Table, run_cli

STUDY = """\
scenario = "paper-three"
duration_s = 300.0
[grid]
"field.k4" = [0.05, 0.1, 0.2, 0.5]
"target.speed_mps" = [0.18, 0.36, 0.72, 1.44]
"""
FLIGHTS = 16


def sweep_wall_s(spec: Path, workers: int, table: Path) -> float:
    """Wall time of one ``gcs sweep SPEC --workers N --table TABLE`` process, start to exit."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "gcs", "sweep", str(spec), "--workers", str(workers), "--table",
                    str(table)], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def measure(repeats: int, workers: Sequence[int]) -> Table:
    table = Table(f"Studies: gcs sweep of {FLIGHTS} offline flights (paper-three, point masses, 300 s each)",
                  ["workers", "whole command, median", "range", "speed-up over one after another"])
    counts = [1, *(n for n in workers if n != 1)]
    walls: dict[int, list[float]] = {n: [] for n in counts}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        spec = Path(tmp) / "study.toml"
        spec.write_text(STUDY, encoding="utf-8")
        for k in range(repeats):
            for n in counts:
                walls[n].append(sweep_wall_s(spec, n, Path(tmp) / f"table-{n}-{k}.csv"))
    serial = statistics.median(walls[1])
    for n in counts:
        median = statistics.median(walls[n])
        table.rows.append([f"{n}" + (" (one after another)" if n == 1 else " local processes"), f"{median:.1f} s",
                           f"{min(walls[n]):.1f}-{max(walls[n]):.1f} s",
                           "reference" if n == 1 else f"{serial / median:.2f}x"])
    table.notes.append(f"median of {repeats} runs each, interleaved; each run writes a fresh table, so every "
                       "flight is flown")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[2], help="local worker counts besides 1")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.repeats, args.workers)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
