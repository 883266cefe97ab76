"""What the benchmarks share: the machine description, medians, tables, /proc readings."""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata

CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")


@dataclass
class Table:
    """One benchmark's figures: a title, column names, rows of formatted cells, notes."""

    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |",
                 "|" + "|".join("---" for _ in self.columns) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        if self.notes:
            lines += [""] + [f"- {note}" for note in self.notes]
        return "\n".join(lines) + "\n"

    def text(self) -> str:
        widths = [max(len(c), *(len(r[k]) for r in self.rows)) if self.rows else len(c)
                  for k, c in enumerate(self.columns)]
        lines = [self.title, "  ".join(c.rjust(w) for c, w in zip(self.columns, widths))]
        lines += ["  ".join(cell.rjust(w) for cell, w in zip(row, widths)) for row in self.rows]
        lines += [f"  {note}" for note in self.notes]
        return "\n".join(lines)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """Cores, CPU, Python and the versions of the libraries the figures depend on."""
    versions = ", ".join(f"{name} {metadata.version(name)}" for name in ("numpy", "numba", "scipy", "pymavlink"))
    return (f"{os.cpu_count()} cores ({_cpu_model()}), {platform.system()} {platform.machine()}, "
            f"Python {platform.python_version()}, {versions}")


def load_average() -> str:
    """The 1, 5 and 15 minute load averages and the cores they share, as a table note gives them."""
    return " / ".join(f"{value:.1f}" for value in os.getloadavg()) + f" on {os.cpu_count()} cores"


REAP_TIMEOUT_S = 10.0  # a stopped sitl-fleet, gcs run or MAVProxy exits well within this


def reap(process: subprocess.Popen, timeout_s: float = REAP_TIMEOUT_S) -> None:
    """Stop a child the benchmarks or tests started: SIGTERM, wait, SIGKILL if it does not exit in ``timeout_s``."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def median_of(repeats: int, measure: Callable[[], float]) -> float:
    """The median of ``repeats`` calls of ``measure``."""
    return statistics.median(measure() for _ in range(repeats))


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, s (from /proc/PID/stat)."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S


def peak_rss_mb(pid: int) -> float:
    """Peak resident memory of process ``pid``, MB (VmHWM of /proc/PID/status)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    raise OSError(f"no VmHWM for process {pid}")


def timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of ``fn``, s."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def run_cli(description: str, add_arguments: Callable[[argparse.ArgumentParser], None],
            measure: Callable[[argparse.Namespace], Sequence[Table]], argv: Sequence[str] | None) -> int:
    """Parse ``argv``, print the machine, measure and print the tables."""
    parser = argparse.ArgumentParser(description=description)
    add_arguments(parser)
    args = parser.parse_args(argv)
    print(machine(), flush=True)
    for table in measure(args):
        print()
        print(table.text(), flush=True)
    return 0
