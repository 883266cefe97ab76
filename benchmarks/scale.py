"""Scale: what each process costs per vehicle, the batch codec against pymavlink, up to a thousand vehicles.

``python -m benchmarks.scale [--counts 100 250 500 1000] [--codecs batch pymavlink]
[--duration 120]``.

For each N and each codec, one ``sitl-fleet`` and one ``gcs run`` fly the grid formation
(``gcs scenario grid --count N``) in real time, both processes with the same ``--codec``:
``batch`` packs and reads a tick's LOCAL_POSITION_NED, ATTITUDE and SET_POSITION_TARGET_LOCAL_NED
for all vehicles at once (:mod:`protocol.batch_codec`), ``pymavlink`` one message at a time
(the path before it). Every network of the fleet is behind one port (``--shared-port``); one
network holds 254 system ids, so 500 vehicles are two networks of 250 and 1000 four, each a
``--network`` of the one ``gcs run``. Physics at 400 Hz; the vehicles stream
LOCAL_POSITION_NED at 20 Hz, ATTITUDE at 5 Hz, HEARTBEAT and SYS_STATUS at 1 Hz; the ground
station sends setpoints at 20 Hz to every vehicle.

Per row: whether it held real time (real-time factor ≥ 0.98 over the whole run, every vehicle
≥ 19 Hz of setpoints over the whole formation, every vehicle fed, none lost or released, never
behind), the flight's verdict (the scenario's properties: safety distance, clearance, flown to
the end, ...) beside the verdict of ``gcs simulate`` on the same scenario (the law's own, with
no MAVLink in the way), CPU seconds per vehicle per simulated second of each process (the
ground station's start-up imports left out), and both processes' peak resident memory. The
notes give, per N, the ratio of the batch path's cost to pymavlink's, and the largest N that
held real time on each path.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from benchmarks import pair, shared_link
from benchmarks.common import Table, load_average, run_cli

COUNTS = (100, 250, 500, 1000)
CODECS = ("batch", "pymavlink")
VERDICT_FAILED_EXIT = 3  # gcs run's exit when the flight broke a property of its scenario


def fly(count: int, codec: str, *, workdir: Path, duration_s: float, startup_cpu_s: float) -> pair.PairResult:
    """One real-time flight of the ``count``-vehicle grid behind shared ports, both processes on ``codec``."""
    scenario = shared_link.grid_file(workdir, count, duration_s)
    return shared_link.fly("shared", count, scenario=scenario, workdir=workdir, duration_s=duration_s,
                           extra_fleet=("--codec", codec), extra_gcs=("--codec", codec), startup_cpu_s=startup_cpu_s,
                           tag=f"{codec}-{count}")


def real_time_misses(result: pair.PairResult) -> list[str]:
    """How a flight fell short of real time, as this benchmark's docstring says (empty: it held; the
    verdict apart, see :func:`verdict`)."""
    metrics = result.metrics or {}
    misses = [] if result.gcs_exit in (0, VERDICT_FAILED_EXIT) and result.metrics is not None else [
        f"gcs run exited {result.gcs_exit}"]
    if result.rtf < shared_link.REAL_TIME_FACTOR:
        misses.append(f"real-time factor {result.rtf:.3f}")
    if result.setpoint_hz is None or result.setpoint_hz < shared_link.SETPOINT_HZ:
        misses.append("setpoints " + ("—" if result.setpoint_hz is None else f"{result.setpoint_hz:.2f} Hz"))
    if result.fed < result.vehicles:
        misses.append(f"{result.vehicles - result.fed} of {result.vehicles} vehicles got no setpoint")
    lost = {e["vehicle"] for e in metrics.get("events", ()) if e.get("event") == "lost"}
    if lost:
        misses.append(f"lost: {len(lost)} of {result.vehicles} vehicles")
    if metrics.get("released"):
        misses.append(f"released: {len(metrics['released'])} of {result.vehicles} vehicles")
    if result.behind_warnings:
        misses.append(f"said {result.behind_warnings} time(s) it fell behind the vehicles")
    return misses


def held(result: pair.PairResult) -> bool:
    """Real time held (:func:`real_time_misses` found nothing)."""
    return not real_time_misses(result)


def verdict(metrics: dict | None) -> str:
    """A flight's verdict in a few words: passed, or the checks it failed."""
    if not metrics or "verdict" not in metrics:
        return "none (no metrics)"
    found = metrics["verdict"]
    return "passed" if found["passed"] else "failed: " + ", ".join(found["failed"])


def offline_verdict(scenario: Path, workdir: Path) -> str:
    """The verdict of ``gcs simulate`` on ``scenario``: what the law itself does, no MAVLink in the way."""
    metrics = workdir / f"{scenario.stem}-offline.json"
    subprocess.run([sys.executable, "-m", "gcs", "simulate", str(scenario), "--metrics-json", str(metrics)],
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False, timeout=1800)
    return verdict(json.loads(metrics.read_text()) if metrics.exists() else None)


def measure(counts: Sequence[int] = COUNTS, codecs: Sequence[str] = CODECS, duration_s: float = 120.0) -> Table:
    table = Table(f"Scale: sitl-fleet + gcs run behind shared ports, real time, {duration_s:g} s of formation",
                  ["N", "networks", "codec", "held real time", "real-time factor", "setpoints/vehicle (lowest)",
                   "verdict", "offline verdict", "fleet CPU-s/vehicle/sim-s", "gcs CPU-s/vehicle/sim-s",
                   "fleet peak RSS", "gcs peak RSS"])
    startup = pair.startup_cpu_s()
    load = load_average()
    costs: dict[tuple[int, str], tuple[float, float]] = {}
    largest: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="scale-") as tmp:
        for count in counts:
            offline = offline_verdict(shared_link.grid_file(Path(tmp), count, duration_s), Path(tmp))
            for codec in codecs:
                result = fly(count, codec, workdir=Path(tmp), duration_s=duration_s, startup_cpu_s=startup)
                per = result.vehicles * result.sim_s
                costs[count, codec] = (result.fleet_cpu_s / per, result.gcs_cpu_s / per)
                misses = real_time_misses(result)
                ok = not misses
                if ok:
                    largest[codec] = max(largest.get(codec, 0), count)
                table.rows.append([
                    str(count), str(shared_link.network_count(count)), codec,
                    "yes" if ok else "no: " + "; ".join(misses),
                    f"{result.rtf:.3f}", "—" if result.setpoint_hz is None else f"{result.setpoint_hz:.2f} Hz",
                    verdict(result.metrics), offline,
                    f"{costs[count, codec][0]:.5f}", f"{costs[count, codec][1]:.5f}",
                    f"{result.fleet_rss_mb:.0f} MB", f"{result.gcs_rss_mb:.0f} MB"])
                if result.gcs_exit not in (0, VERDICT_FAILED_EXIT):
                    table.notes.append(f"N = {count} {codec}: gcs run's last words: {result.gcs_tail}")
                print(f"N = {count} {codec}: " + " | ".join(table.rows[-1][3:]), file=sys.stderr, flush=True)
    for count in counts:
        if (count, "batch") in costs and (count, "pymavlink") in costs:
            (fleet_b, gcs_b), (fleet_p, gcs_p) = costs[count, "batch"], costs[count, "pymavlink"]
            table.notes.append(f"N = {count}, batch / pymavlink: the fleet's cost {fleet_b / fleet_p:.2f}, "
                               f"the ground station's {gcs_b / gcs_p:.2f}")
    for codec in codecs:
        table.notes.append(f"largest N of {', '.join(map(str, counts))} that held real time with {codec}: "
                           + (str(largest[codec]) if codec in largest else "none"))
    table.notes.append(f"load average (1, 5, 15 min) before: {load}; after: {load_average()}; the ground station's "
                       f"start-up imports ({startup:.1f} CPU-s) left out; vehicles stream "
                       f"{', '.join(shared_link.TARGET_STREAMS)} Hz unasked")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--counts", type=int, nargs="+", default=list(COUNTS))
    parser.add_argument("--codecs", nargs="+", choices=CODECS, default=list(CODECS))
    parser.add_argument("--duration", type=float, default=120.0, help="formation time, s (default 120)")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.counts, args.codecs, args.duration)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
