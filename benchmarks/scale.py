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

Per row: whether it holds real time (real-time factor ≥ 0.98 over the whole run, every vehicle
≥ 19 Hz of setpoints over the whole formation, none lost or released, gcs run exits 0 with its
verdict passed, never behind), CPU seconds per vehicle per simulated second of each process
(the ground station's start-up imports left out), and both processes' peak resident memory.
The notes give, per N, the ratio of the batch path's cost to pymavlink's, and the largest N
that held real time on each path.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from benchmarks import pair, shared_link
from benchmarks.common import Table, load_average, run_cli

COUNTS = (100, 250, 500, 1000)
CODECS = ("batch", "pymavlink")


def fly(count: int, codec: str, *, workdir: Path, duration_s: float, startup_cpu_s: float) -> pair.PairResult:
    """One real-time flight of the ``count``-vehicle grid behind shared ports, both processes on ``codec``."""
    scenario = shared_link.grid_file(workdir, count, duration_s)
    return shared_link.fly("shared", count, scenario=scenario, workdir=workdir, duration_s=duration_s,
                           extra_fleet=("--codec", codec), extra_gcs=("--codec", codec), startup_cpu_s=startup_cpu_s,
                           tag=f"{codec}-{count}")


def held(result: pair.PairResult) -> bool:
    """Real time held, as this benchmark's docstring says: shared_link's test, with the verdict and no lag."""
    return shared_link.holds_real_time(result) and not result.problems()


def measure(counts: Sequence[int] = COUNTS, codecs: Sequence[str] = CODECS, duration_s: float = 120.0) -> Table:
    table = Table(f"Scale: sitl-fleet + gcs run behind shared ports, real time, {duration_s:g} s of formation",
                  ["N", "networks", "codec", "holds real time", "real-time factor", "setpoints/vehicle (lowest)",
                   "fleet CPU-s/vehicle/sim-s", "gcs CPU-s/vehicle/sim-s", "fleet peak RSS", "gcs peak RSS"])
    startup = pair.startup_cpu_s()
    load = load_average()
    costs: dict[tuple[int, str], tuple[float, float]] = {}
    largest: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="scale-") as tmp:
        for count in counts:
            for codec in codecs:
                result = fly(count, codec, workdir=Path(tmp), duration_s=duration_s, startup_cpu_s=startup)
                per = result.vehicles * result.sim_s
                costs[count, codec] = (result.fleet_cpu_s / per, result.gcs_cpu_s / per)
                ok = held(result)
                if ok:
                    largest[codec] = max(largest.get(codec, 0), count)
                table.rows.append([
                    str(count), str(shared_link.network_count(count)), codec,
                    "yes" if ok else "no: " + "; ".join(result.problems() or ["below real time"]),
                    f"{result.rtf:.3f}", "—" if result.setpoint_hz is None else f"{result.setpoint_hz:.2f} Hz",
                    f"{costs[count, codec][0]:.5f}", f"{costs[count, codec][1]:.5f}",
                    f"{result.fleet_rss_mb:.0f} MB", f"{result.gcs_rss_mb:.0f} MB"])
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
