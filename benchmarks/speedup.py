"""Speed-up over MAVLink: ``paper-seven-continuous`` (1000 s) with sitl-fleet + gcs run on loopback.

``python -m benchmarks.speedup [--runs lockstep+poll lockstep 20 10]``. Flies the scenario once
per run, the last being the reference: a number is a paced ``--speedup``, ``lockstep`` is
``sitl-fleet --lockstep`` (no bound on the pace; ``lockstep:LEAD`` with ``--lockstep-lead
LEAD``), and ``+poll`` runs both processes with ``--busy-poll`` (:mod:`protocol.busy_poll`).
The same vehicle-time formation should come out whatever the pace, so the report gives the
wall time of each run and how far its positions (the metrics' 1 s trajectory samples) are
from the reference's, with the paper's metrics of all.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from benchmarks import pair
from benchmarks.common import Table, run_cli
from benchmarks.fleet_scale import TARGET_STREAMS
from gcs.scenarios.scenario import SCENARIO_PACKAGE, load_scenario
from sitl_sim.lockstep import DEFAULT_LEAD_S

SCENARIO = "paper-seven-continuous"
RUNS = ("lockstep+poll", "lockstep:0.05+poll", "40+poll", "lockstep", "lockstep:0.05", "40", "20", "10")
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


def measure(runs: Sequence[str] = RUNS, scenario: str = SCENARIO, autopilot: str = "px4") -> Table:
    table = Table(f"Speed-up over MAVLink: {scenario}, sitl-fleet + gcs run ({autopilot}) on loopback",
                  ["pace", "formation wall time", "gcs run wall time", "formation (vehicle time)",
                   "fleet real-time factor",
                   *(label for _, label in METRICS), "max position gap to reference"])
    load = os.getloadavg()[0]
    results = [fly(scenario, r, autopilot) for r in runs]
    reference = results[-1].metrics
    for name, run in zip(runs, results):
        m = run.metrics or {}
        gap = trajectory_gap_m(m, reference) if m and reference and run is not results[-1] else math.nan
        pace = "—" if run.lockstep_stalls is not None else f"{run.rtf:.3f}"
        formation = "—" if run.formation_wall_s is None else f"{run.formation_wall_s:.1f} s"
        table.rows.append([run_label(name), formation, f"{run.gcs_wall_s:.1f} s",
                           f"{m.get('sim_time_s', math.nan):.0f} s", pace,
                           *("—" if m.get(key) is None else f"{m[key]:.2f}" for key, _ in METRICS),
                           "reference" if run is results[-1] else f"{gap:.2f} m"])
        if run.lockstep_stalls is not None:
            table.notes.append(f"{run_label(name)}: the fleet reached {run.sim_s / run.wall_s:.1f}× over its whole "
                               f"run ({run.sim_s:.0f} s of sim time, with the free run before the ground station "
                               f"connects), waited {run.lockstep_waited_s:.1f} s of wall time for setpoints, "
                               f"{run.lockstep_stalls} vehicle stalls (the ground station's exit at the end)")
        if run.gcs_exit != 0:
            table.notes.append(f"{run_label(name)}: gcs run exited {run.gcs_exit}: …{run.gcs_tail}")
    table.notes.append("formation wall time: the 1000 s of formation, as gcs run reports it; gcs run wall time: the "
                       "whole run, with connecting, take-off and landing; the real-time factor is the fleet's, "
                       "relative to its speed-up (lock-step: no target pace)")
    table.notes.append(f"vehicles stream {', '.join(TARGET_STREAMS)} Hz unasked, as in the fleet-scale runs")
    table.notes.append(f"load average at the start: {load:.1f} on {os.cpu_count()} cores")
    return table


def main(argv: Sequence[str] | None = None) -> int:
    def arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--runs", nargs="+", default=list(RUNS), metavar="RUN",
                            help="SPEEDUP, lockstep or lockstep:LEAD_S, each with an optional +poll; the last is "
                                 f"the reference (default {' '.join(RUNS)})")
        parser.add_argument("--scenario", default=SCENARIO)
        parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    return run_cli(__doc__.splitlines()[0], arguments, lambda a: [measure(a.runs, a.scenario, a.autopilot)], argv)


if __name__ == "__main__":
    raise SystemExit(main())
