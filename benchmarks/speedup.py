"""Speed-up over MAVLink: ``paper-seven-continuous`` (1000 s) with sitl-fleet + gcs run on loopback.

``python -m benchmarks.speedup [--runs lockstep+poll lockstep 20 10] [--repeat N]``. Flies the
scenario once per run (``--repeat`` times, interleaved), the last being the reference: a
number is a paced ``--speedup``, ``lockstep`` is ``sitl-fleet --lockstep`` (no bound on the
pace; ``lockstep:LEAD`` with ``--lockstep-lead LEAD``), and ``+poll`` runs both processes
with ``--busy-poll`` (:mod:`protocol.busy_poll`). The same vehicle-time formation should come
out whatever the pace, so the report gives the wall time of each run (the whole ``gcs run``
first, what a user waits for, then its formation) and how far its positions (the metrics' 1 s
trajectory samples) are from the reference's, with the paper's metrics of all.
"""
from __future__ import annotations

import argparse
import math
import statistics
import tempfile
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from benchmarks import pair
from benchmarks.common import Table, load_average, run_cli
from benchmarks.fleet_scale import TARGET_STREAMS
from gcs.scenarios.scenario import SCENARIO_PACKAGE, load_scenario
from protocol.cli_types import positive_int
from sitl_sim.lockstep import DEFAULT_LEAD_S

SCENARIO = "paper-seven-continuous"
RUNS = ("lockstep+poll", "lockstep:0.05+poll", "lockstep", "lockstep:0.05", "40", "20", "10")
POLL_SUFFIX = "+poll"
METRICS = (("leader_target_distance_final_m", "leader-target end (m)"), ("min_pair_distance_m", "closest pair (m)"),
           ("min_obstacle_distance_m", "closest obstacle (m)"), ("formation_settled_time_s", "settled at (s)"))


def trajectory_gap_m(a: dict, b: dict) -> float:
    """Largest distance between the positions of two runs' trajectories at their common sample times."""
    pos_a = {round(e["t_s"], 3): np.array(e["pos_m"]) for e in a["trajectory"]}
    pos_b = {round(e["t_s"], 3): np.array(e["pos_m"]) for e in b["trajectory"]}
    common = sorted(set(pos_a) & set(pos_b))
    return max(float(np.linalg.norm(pos_a[t] - pos_b[t], axis=1).max()) for t in common)


def parse_run(text: str) -> tuple[float | None, float | None, bool]:
    """``"20"`` -> (20, None, False): paced; ``"lockstep"`` -> (None, default lead, False); ``"lockstep:0.05"``
    -> (None, 0.05, False); a ``+poll`` suffix makes the last True (both processes ``--busy-poll``)."""
    poll = text.endswith(POLL_SUFFIX)
    text = text.removesuffix(POLL_SUFFIX)
    if text.startswith("lockstep"):
        _, _, lead = text.partition(":")
        return None, float(lead) if lead else DEFAULT_LEAD_S, poll
    return float(text), None, poll


def run_label(text: str) -> str:
    speedup, lead, poll = parse_run(text)
    pace = f"{speedup:g}×" if speedup is not None else f"lock-step, lead {lead * 1000:g} ms"
    return pace + (", busy poll" if poll else "")


def fly(scenario: str, run: str, autopilot: str) -> pair.PairResult:
    count = load_scenario(scenario).vehicle_count
    speedup, lead, poll = parse_run(run)
    polling = ("--busy-poll",) if poll else ()
    fleet_args = (() if lead is None else ("--lockstep", "--lockstep-lead", f"{lead:g}")) + polling
    with resources.as_file(resources.files(SCENARIO_PACKAGE) / f"{scenario}.toml") as path, \
            tempfile.TemporaryDirectory(prefix="speedup-") as tmp:
        running = pair.start(Path(tmp), f"run-{run.replace(':', '-')}", Path(path), count, speedup=speedup,
                             autopilot=autopilot, streams=TARGET_STREAMS, fleet_args=fleet_args,
                             gcs_args=polling)
        return pair.finish(running, timeout_s=3 * 1200.0 / (speedup or 10.0) + 120.0)


def spread(values: Sequence[float], fmt: str, unit: str = "") -> str:
    """One value, or the median of repeats with their range: ``29.4 s (21.0-30.4 s, 5 runs)``."""
    if len(values) == 1:
        return f"{values[0]:{fmt}}{unit}"
    return (f"{statistics.median(values):{fmt}}{unit} ({min(values):{fmt}}-{max(values):{fmt}}{unit}, "
            f"{len(values)} runs)")


def metric_cell(flights: Sequence[pair.PairResult], key: str) -> str:
    """A metric of the repeats: one value when they agree to the cell's precision, else their range; how many
    had none (``—``) when some had."""
    values = sorted(round(f.metrics[key], 2) for f in flights if (f.metrics or {}).get(key) is not None)
    missing = len(flights) - len(values)
    if not values:
        return "—"
    cell = f"{values[0]:.2f}" if values[0] == values[-1] else f"{values[0]:.2f}-{values[-1]:.2f}"
    return cell + (f" (— in {missing} of {len(flights)})" if missing else "")


def measure(runs: Sequence[str] = RUNS, scenario: str = SCENARIO, autopilot: str = "px4", repeat: int = 1) -> Table:
    table = Table(f"Speed-up over MAVLink: {scenario}, sitl-fleet + gcs run ({autopilot}) on loopback",
                  ["pace", "gcs run wall time (whole command)", "formation wall time", "formation (vehicle time)",
                   "fleet real-time factor", *(label for _, label in METRICS), "max position gap to reference"])
    load = load_average()
    flights: dict[str, list[pair.PairResult]] = {run: [] for run in runs}
    # Interleaved, so that the machine's speed, which drifts from one half hour to the next, weighs on every
    # run alike.
    for _ in range(repeat):
        for run in runs:
            flights[run].append(fly(scenario, run, autopilot))
    reference_run = runs[-1]
    reference = flights[reference_run][0].metrics
    for name, repeats in flights.items():
        lockstep = repeats[0].lockstep_stalls is not None
        formation = [f.formation_wall_s for f in repeats if f.formation_wall_s is not None]
        gaps = [trajectory_gap_m(f.metrics, reference) for f in repeats if f.metrics and reference]
        table.rows.append([
            run_label(name), spread([f.gcs_wall_s for f in repeats], ".1f", " s"),
            spread(formation, ".1f", " s") if formation else "—",
            spread([(f.metrics or {}).get("sim_time_s", math.nan) for f in repeats], ".0f", " s"),
            "—" if lockstep else spread([f.rtf for f in repeats], ".3f"),
            *(metric_cell(repeats, key) for key, _ in METRICS),
            "reference" if name == reference_run else (f"{max(gaps):.2f} m" if gaps else "—")])
        if lockstep:
            table.notes.append(
                f"{run_label(name)}: the fleet reached {spread([f.sim_s / f.wall_s for f in repeats], '.1f', '×')} "
                f"over its whole run ({spread([f.sim_s for f in repeats], '.0f', ' s')} of sim time, with the free "
                "run before the ground station connects), waited "
                f"{spread([f.lockstep_waited_s or 0.0 for f in repeats], '.1f', ' s')} of wall time for setpoints, "
                f"{max(f.lockstep_stalls or 0 for f in repeats)} vehicle stalls at most (the ground station's exit "
                "at the end)")
        for k, flight in enumerate(repeats):
            if flight.problems():
                table.notes.append(f"{run_label(name)}, run {k + 1}: {'; '.join(flight.problems())}")
    table.notes.append("gcs run wall time: the whole command, what a user waits for, with connecting, take-off and "
                       "landing; formation wall time: its formation alone, as gcs run reports it; the "
                       "real-time factor is the fleet's, relative to its speed-up (lock-step: no target pace)")
    if repeat > 1:
        table.notes.append(f"each run flown {repeat} times, interleaved (every run once, then again): times are the "
                           "median with the range; a metric shows the range when the repeats differ; the gap to the "
                           f"reference is the largest of the repeats, against the first {run_label(reference_run)} "
                           "flight")
    table.notes.append(f"vehicles stream {', '.join(TARGET_STREAMS)} Hz unasked, as in the fleet-scale runs")
    table.notes.append(f"load average (1, 5, 15 min) at the start: {load}")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--runs", nargs="+", default=list(RUNS), metavar="RUN",
                        help="SPEEDUP, lockstep or lockstep:LEAD_S, each with an optional +poll; the last is "
                             f"the reference (default {' '.join(RUNS)})")
    parser.add_argument("--repeat", type=positive_int, default=1, metavar="N",
                        help="fly every run N times, interleaved, and give the median, min and max (default 1)")
    parser.add_argument("--scenario", default=SCENARIO)
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.runs, args.scenario, args.autopilot, args.repeat)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
