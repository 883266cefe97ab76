"""Fleet scale: one ``sitl-fleet`` and one ``gcs run`` flying a generated grid formation.

``python -m benchmarks.fleet_scale [--counts 10 50 100 250 500] [--duration 60]``.

For each N: write ``gcs scenario grid --count N`` to a file, start ``sitl-fleet --scenario``
on it (physics at 400 Hz, real time), fly it with ``gcs run`` (setpoints at 20 Hz to every
vehicle for ``--duration`` s of formation, plus take-off and landing), stop the fleet, and
report

* the real-time factor over the whole run and its lowest 5 s window (the fleet's summary);
* whether it flew: gcs run's exit, every vehicle fed, none lost or released, the metrics'
  verdict, and how many times gcs run said it fell behind the vehicles;
* the setpoint rate every vehicle received, from its first setpoint to the last one of its
  fleet, on its own clock, and the longest gap, the one after its last setpoint included (the
  fleet's summary);
* CPU seconds per vehicle per simulated second of each process (from /proc and ``wait4``,
  without the ground station's start-up imports) and the fleet's peak resident memory.

MAVLink system ids are 8 bits, so one fleet and one ground station serve at most 254
vehicles: past 250 the run is split into formations of at most 250, each its own
``sitl-fleet`` and ``gcs run`` flying its own grid, all at once on this machine (the table
says so in its "flown as" column).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from benchmarks import pair
from benchmarks.common import Table, load_average, run_cli
from gcs.scenarios.grid import grid_scenario_toml

COUNTS = (10, 50, 100, 250, 500)
# The telemetry of the targets: what the vehicles send before the GCS asks for more.
TARGET_STREAMS = ("HEARTBEAT=1", "SYS_STATUS=1", "ATTITUDE=5", "LOCAL_POSITION_NED=20")
SHARD_SIZE = 250


def run_fleet(count: int, *, duration_s: float, autopilot: str = "px4", streams: Sequence[str] = TARGET_STREAMS,
              gcs_startup_cpu_s: float = 0.0) -> list[pair.PairResult]:
    """Fly ``count`` vehicles in real time (in shards of at most 250, all at once); one result per shard."""
    shards = math.ceil(count / SHARD_SIZE)
    sizes = [count // shards + (1 if k < count % shards else 0) for k in range(shards)]
    with tempfile.TemporaryDirectory(prefix="fleet-scale-") as tmp:
        fleets: list[pair.StartedFleet] = []
        running: list[pair.RunningPair] = []
        try:
            # Every fleet binds its ports before any ground station opens its sockets: those take
            # ephemeral ports, the range where free_udp_base finds the next shard's.
            scenarios = []
            for k, size in enumerate(sizes):
                scenario = Path(tmp) / f"grid-{size}-{k}.toml"
                scenario.write_text(grid_scenario_toml(count=size, duration_s=duration_s), encoding="utf-8")
                scenarios.append(scenario)
                fleets.append(pair.start_fleet(Path(tmp), f"shard{k}", scenario, size, speedup=1.0,
                                               autopilot=autopilot, streams=streams))
            for k, (scenario, started) in enumerate(zip(scenarios, fleets)):
                running.append(pair.start_gcs(Path(tmp), f"shard{k}", scenario, started))
            return [pair.finish(p, timeout_s=3 * (duration_s + 200.0), gcs_startup_cpu_s=gcs_startup_cpu_s)
                    for p in running]
        finally:
            for process in [f.fleet for f in fleets] + [p.gcs for p in running]:
                if process.poll() is None:
                    process.kill()
                    process.wait()


def flown_as(sizes: Sequence[int]) -> str:
    """What a row is: one formation, or several at once, each with its own fleet and ground station."""
    if len(sizes) == 1:
        return "one formation: one sitl-fleet, one gcs run"
    return (f"{len(sizes)} formations of {' + '.join(map(str, sizes))} at once, each its own sitl-fleet and gcs run "
            "(system ids are 8 bits)")


def measure(counts: Sequence[int] = COUNTS, duration_s: float = 60.0, autopilot: str = "px4",
            streams: Sequence[str] = TARGET_STREAMS) -> Table:
    table = Table(f"Fleet scale: sitl-fleet + gcs run, {autopilot}, real time, {duration_s:g} s of formation",
                  ["N", "flown as", "outcome", "real-time factor", "lowest 5 s", "packets sent/vehicle/s",
                   "setpoints/vehicle (lowest)", "longest gap", "fell behind", "fleet CPU-s/vehicle/sim-s",
                   "gcs CPU-s/vehicle/sim-s", "fleet peak RSS"])
    startup = pair.startup_cpu_s()
    load = load_average()
    for count in counts:
        shards = run_fleet(count, duration_s=duration_s, autopilot=autopilot, streams=streams,
                           gcs_startup_cpu_s=startup)
        sim = min(s.sim_s for s in shards)
        rates = [s.setpoint_hz for s in shards]
        gaps = [s.longest_gap_s for s in shards]
        problems = [f"formation {k}: {problem}" if len(shards) > 1 else problem
                    for k, s in enumerate(shards) for problem in s.problems()]
        lows = [s.lowest_window_rtf for s in shards if s.lowest_window_rtf is not None]
        table.rows.append([
            str(count), flown_as([s.vehicles for s in shards]), "FAILED" if problems else "flew",
            f"{min(s.rtf for s in shards):.3f}", f"{min(lows):.3f}" if lows else "—",
            f"{max(s.sent_per_vehicle_hz or 0.0 for s in shards):.1f}",
            "—" if None in rates else f"{min(rates):.2f} Hz",
            "—" if None in gaps else f"{max(gaps):.2f} s",
            f"{sum(s.behind_warnings for s in shards)} times",
            f"{sum(s.fleet_cpu_s for s in shards) / (count * sim):.5f}",
            f"{sum(s.gcs_cpu_s for s in shards) / (count * sim):.5f}",
            f"{max(s.fleet_rss_mb for s in shards):.0f} MB"])
        if problems:
            exits = [s.gcs_tail for s in shards if s.gcs_exit != 0]
            table.notes.append(f"N = {count} FAILED: {'; '.join(problems)}"
                               + (f"; gcs run's last words: {exits[0]}" if exits else ""))
        print(f"N = {count}: " + " | ".join(table.rows[-1][2:]), file=sys.stderr, flush=True)
    table.notes.append(f"load average (1, 5, 15 min) before: {load}; after: {load_average()} (other work on the "
                       "machine lowers the real-time factor)")
    table.notes.append(f"vehicles stream {', '.join(streams) or 'their autopilot defaults'} Hz unasked; "
                       "gcs run asks for LOCAL_POSITION_NED at its 20 Hz setpoint rate")
    table.notes.append("outcome: FAILED when gcs run exits non-zero, a vehicle got no setpoint, was lost or released "
                       "(the metrics' events and released), the metrics' verdict failed, or gcs run said it fell "
                       "behind the vehicles (fell behind: how many times it said so, gcs.flight.lag)")
    table.notes.append("real-time factor: sim time / wall time of the fleet, whole run (start-up, take-off, "
                       "formation, landing); setpoint rate: per vehicle, the setpoints it received from its first "
                       "one to the last one any vehicle of its fleet received (the end of the formation), on its "
                       "own clock, so a vehicle no longer fed shows it; longest gap: counting the one from a "
                       "vehicle's last setpoint to the fleet's; CPU per vehicle per simulated second, the ground "
                       f"station's start-up imports ({startup:.1f} CPU-s) left out")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--counts", type=int, nargs="+", default=list(COUNTS))
    parser.add_argument("--duration", type=float, default=60.0, help="formation time, s (default 60)")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    parser.add_argument("--default-streams", action="store_true",
                        help="the autopilot's own default streams instead of " + " ".join(TARGET_STREAMS))


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.counts, args.duration, args.autopilot, () if args.default_streams else TARGET_STREAMS)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
