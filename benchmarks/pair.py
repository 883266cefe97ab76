"""One ``sitl-fleet`` and one ``gcs run`` on a scenario file, as separate processes on loopback.

What :mod:`benchmarks.fleet_scale` and :mod:`benchmarks.speedup` measure with: start the fleet
and wait until it serves, fly the scenario, stop the fleet, and read back the fleet's summary
line, the ground station's metrics, and both processes' CPU time (/proc and ``wait4``).
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.common import cpu_seconds, peak_rss_mb
from gcs.flight.demo import SITL_STARTUP_TIMEOUT_S, free_udp_base

_FORMATION = re.compile(r"s of formation in ([\d.]+) s wall time")  # gcs run's summary title
_SUMMARY = re.compile(r"(?P<sim>[\d.]+) s of sim time in (?P<wall>[\d.]+) s wall, "
                      r"(?:real-time factor (?P<rtf>[\d.]+) at --speedup [\d.e+]+"
                      r"|lock-step at (?P<ratio>[\d.]+)x \(--speedup [\w.+]+\), waited (?P<waited>[\d.]+) s for "
                      r"setpoints, (?P<stalls>\d+) stalls)"
                      r"(?:, lowest 5 s window (?P<low>[\d.]+))?"
                      r"(?:; sent (?P<tx>[\d.]+) packets/s per vehicle)?")
# Its setpoint part, after what the fleet says of impairments, outages and signing, if anything.
_SETPOINTS = re.compile(r"; setpoints to (?P<fed>\d+)/(?P<n>\d+) vehicles at (?P<lo>[\d.]+)-(?P<hi>[\d.]+) Hz"
                        r" of sim time from each one's first to the fleet's last, longest gap (?P<gap>[\d.]+) s$")
# gcs run's warning that it answers the vehicles' reports a period late (gcs.flight.lag.AnswerLag).
BEHIND_WARNING = "the ground station is behind the vehicles"


@dataclass
class PairResult:
    """One flight: the fleet's summary figures, both processes' costs, the ground station's outcome."""

    vehicles: int
    sim_s: float
    wall_s: float
    rtf: float
    lowest_window_rtf: float | None
    sent_per_vehicle_hz: float | None
    setpoint_hz: float | None
    longest_gap_s: float | None
    fed: int
    fleet_cpu_s: float
    gcs_cpu_s: float
    fleet_rss_mb: float
    gcs_wall_s: float
    gcs_exit: int
    gcs_tail: str
    metrics: dict[str, Any] | None
    lockstep_waited_s: float | None = None  # lock-step: wall time the fleet waited for setpoints
    lockstep_stalls: int | None = None  # lock-step: vehicles given up on after the wall-time bound
    formation_wall_s: float | None = None  # wall time of the formation alone, as gcs run reports it
    behind_warnings: int = 0  # times gcs run said it fell behind the vehicles
    gcs_rss_mb: float = 0.0  # the ground station's peak resident memory

    def problems(self) -> list[str]:
        """What went wrong in this flight, each in a few words (empty: it flew as it should): gcs run's exit, a
        vehicle never fed, lost or released, the metrics' verdict, the ground station falling behind."""
        found = [f"gcs run exited {self.gcs_exit}"] if self.gcs_exit != 0 else []
        if self.fed < self.vehicles:
            found.append(f"{self.vehicles - self.fed} of {self.vehicles} vehicles got no setpoint")
        metrics = self.metrics or {}
        lost = {e["vehicle"] for e in metrics.get("events", ()) if e.get("event") == "lost"}
        if lost:
            found.append(f"lost: {len(lost)} of {self.vehicles} vehicles")
        if metrics.get("released"):
            found.append(f"released: {len(metrics['released'])} of {self.vehicles} vehicles")
        verdict = metrics.get("verdict")
        if verdict is not None and not verdict["passed"]:
            found.append("verdict failed: " + ", ".join(verdict["failed"]))
        if self.behind_warnings:
            found.append(f"said {self.behind_warnings} time(s) it fell behind the vehicles")
        if self.metrics is None:
            found.append("no metrics")
        return found


@dataclass
class RunningPair:
    count: int
    fleet: subprocess.Popen
    gcs: subprocess.Popen
    fleet_err: Path
    gcs_out: Path
    metrics_json: Path
    fleet_cpu0: float
    gcs_start: float


def wait_cpu(proc: subprocess.Popen, timeout_s: float) -> tuple[int, float]:
    """Reap ``proc`` (killing it after ``timeout_s``); its exit code and CPU seconds."""
    code, cpu_s, _ = wait_usage(proc, timeout_s)
    return code, cpu_s


def wait_usage(proc: subprocess.Popen, timeout_s: float) -> tuple[int, float, float]:
    """Reap ``proc`` (killing it after ``timeout_s``); its exit code, CPU seconds and peak resident memory (MB)."""
    deadline = time.monotonic() + timeout_s
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024  # ru_maxrss: KiB
        if time.monotonic() > deadline:
            proc.kill()
        time.sleep(0.1)


def startup_cpu_s() -> float:
    """CPU seconds ``python -m gcs`` spends importing, before it talks to anyone."""
    return wait_cpu(subprocess.Popen([sys.executable, "-m", "gcs", "scenarios"], stdout=subprocess.DEVNULL), 60.0)[1]


@dataclass
class StartedFleet:
    count: int
    fleet: subprocess.Popen
    base_port: int
    fleet_err: Path
    fleet_cpu0: float


def start_fleet(workdir: Path, tag: str, scenario: Path, count: int, *, speedup: float | None,
                autopilot: str = "px4", streams: Sequence[str] = (), fleet_args: Sequence[str] = ()) -> StartedFleet:
    """Start the fleet for ``scenario`` (``count`` vehicles) and wait until it has bound its ports."""
    base = free_udp_base(count)
    out, err = workdir / f"{tag}-fleet.out", workdir / f"{tag}-fleet.err"
    fleet = subprocess.Popen([sys.executable, "-m", "sitl_sim", "--scenario", str(scenario), "--base-port", str(base),
                              *(("--speedup", f"{speedup:g}") if speedup is not None else ()),
                              "--autopilot", autopilot, *fleet_args,
                              *(arg for stream in streams for arg in ("--stream", stream))],
                             stdout=out.open("w"), stderr=err.open("w"))
    deadline = time.monotonic() + SITL_STARTUP_TIMEOUT_S
    while f"sitl-fleet: {count} vehicles" not in out.read_text():
        if fleet.poll() is not None or time.monotonic() > deadline:
            fleet.kill()
            raise RuntimeError(f"sitl-fleet did not start: {err.read_text()[-500:]}")
        time.sleep(0.1)
    return StartedFleet(count, fleet, base, err, cpu_seconds(fleet.pid))


def start_gcs(workdir: Path, tag: str, scenario: Path, started: StartedFleet, *,
              gcs_args: Sequence[str] = ()) -> RunningPair:
    """Start ``gcs run`` on a started fleet."""
    gcs_out, metrics = workdir / f"{tag}-gcs.out", workdir / f"{tag}-metrics.json"
    gcs = subprocess.Popen([sys.executable, "-m", "gcs", "run", str(scenario), "--base-port", str(started.base_port),
                            "--no-dashboard", "--heartbeat-timeout", "60", "--metrics-json", str(metrics), *gcs_args],
                           stdout=gcs_out.open("w"), stderr=subprocess.STDOUT)
    return RunningPair(started.count, started.fleet, gcs, started.fleet_err, gcs_out, metrics, started.fleet_cpu0,
                       time.monotonic())


def start(workdir: Path, tag: str, scenario: Path, count: int, *, speedup: float | None, autopilot: str = "px4",
          streams: Sequence[str] = (), fleet_args: Sequence[str] = (), gcs_args: Sequence[str] = ()) -> RunningPair:
    """Start the fleet for ``scenario`` (``count`` vehicles), wait until it serves, then start ``gcs run``."""
    started = start_fleet(workdir, tag, scenario, count, speedup=speedup, autopilot=autopilot, streams=streams,
                          fleet_args=fleet_args)
    return start_gcs(workdir, tag, scenario, started, gcs_args=gcs_args)


def _last_words(gcs_text: str) -> str:
    """What a reader needs of ``gcs run``'s output: its one-line error if it gave one, else its last 300 characters."""
    errors = [line for line in gcs_text.splitlines() if line.startswith("gcs run: ")]
    return errors[-1] if errors else "…" + " ".join(gcs_text.split())[-300:]

def finish(pair: RunningPair, *, timeout_s: float, gcs_startup_cpu_s: float = 0.0) -> PairResult:
    """Wait for the flight to end, stop the fleet, and collect the figures."""
    gcs_exit, gcs_cpu, gcs_rss = wait_usage(pair.gcs, timeout_s)
    gcs_wall = time.monotonic() - pair.gcs_start
    fleet_cpu = cpu_seconds(pair.fleet.pid) - pair.fleet_cpu0
    rss = peak_rss_mb(pair.fleet.pid)
    pair.fleet.send_signal(signal.SIGTERM)
    wait_cpu(pair.fleet, 30.0)
    text = pair.fleet_err.read_text()
    summary = next((line for line in reversed(text.splitlines()) if "s of sim time" in line), "")
    m, fed = _SUMMARY.search(summary), _SETPOINTS.search(summary)
    if m is None:
        raise RuntimeError(f"no sitl-fleet summary in {pair.fleet_err}: {text[-500:]}")
    metrics = json.loads(pair.metrics_json.read_text()) if pair.metrics_json.exists() else None
    gcs_text = pair.gcs_out.read_text()
    # In lock-step the fleet reports the speed-up it reached; as a real-time factor it is 1 by definition.
    rtf = float(m["rtf"]) if m["rtf"] else 1.0
    return PairResult(vehicles=pair.count, sim_s=float(m["sim"]), wall_s=float(m["wall"]), rtf=rtf,
                      lowest_window_rtf=float(m["low"]) if m["low"] else None,
                      sent_per_vehicle_hz=float(m["tx"]) if m["tx"] else None,
                      setpoint_hz=float(fed["lo"]) if fed else None,
                      longest_gap_s=float(fed["gap"]) if fed else None, fed=int(fed["fed"]) if fed else 0,
                      fleet_cpu_s=fleet_cpu, gcs_cpu_s=max(0.0, gcs_cpu - gcs_startup_cpu_s), fleet_rss_mb=rss,
                      gcs_rss_mb=gcs_rss,
                      gcs_wall_s=gcs_wall, gcs_exit=gcs_exit,
                      gcs_tail=_last_words(gcs_text), metrics=metrics,
                      formation_wall_s=float(formation[1]) if (formation := _FORMATION.search(gcs_text)) else None,
                      lockstep_waited_s=float(m["waited"]) if m["waited"] else None,
                      lockstep_stalls=int(m["stalls"]) if m["stalls"] else None,
                      behind_warnings=gcs_text.count(BEHIND_WARNING))
