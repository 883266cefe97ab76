"""A scenario's formation flown by ``gcs run`` on real ArduCopter, real PX4 and ``sitl-fleet`` vehicles,
beside its offline run.

``python -m benchmarks.peer_formation --arducopter 3 --px4 0 --sitl 0 --scenario paper-three-continuous
--duration 300 --speedup 1``. The vehicles take the scenario's places in order: ArduCopter first, then
PX4, then ``sitl-fleet``; each boots on the ground under its initial point (the scenario's fleet origin
plus ``initial_positions_m``). The real ones come from :class:`benchmarks.peers.PeerSet`; beside them
each ``sitl-fleet`` vehicle is its own process (``--count 1`` at its home), with its own clock as the
real ones have; a fleet of ``sitl-fleet`` vehicles alone is one process placed by the scenario. All
run at one ``--speedup``. ``gcs run`` is a separate process too, started with the vehicles (it waits
for them; ``--gcs-delay`` starts it later), given one ``--connect`` per vehicle.

The flight is compared with :func:`gcs.offline.simulate` of the same scenario and duration: closest
pair, closest obstacle, tilt, settling time, leader-target distance at the end, and each vehicle's
largest distance from its offline position over the flight (the metrics' 1 s trajectory, the offline
positions interpolated to the flight's sample times); ``--against METRICS`` compares with another
flight instead (a firmware flight's ``metrics.json`` kept by ``--keep``, say). The exit status is non-zero when a property the
flight must keep broke: the scenario's safety distance, its obstacle clearance, a vehicle lost or
released, or ``gcs run`` failing. The reproduction's checks (:func:`gcs.paper.verdicts.check_run`:
reach within 1 m, settled by 1.5x the paper's time, ...) are printed for both runs; they need the
scenario's full duration to mean anything and do not change the exit status.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import Table, machine, reap
from benchmarks.peers import Home, Peer, PeerSet
from gcs.flight.demo import free_udp_base
from gcs.offline.simulate import simulate
from gcs.paper.claims import CASES, group_of
from gcs.paper.flight_analysis import AnalysisError, Track, summarise
from gcs.paper.verdicts import Check, RunVerdict, check_run
from gcs.scenarios.scenario import Scenario, load_scenario
from protocol.frames import GeoPoint, enu_to_geodetic

# System ids: PX4 takes instance + 1 (1-10) itself, so ours start above that.
ARDUCOPTER_SYSID_BASE = 101
SITL_SYSID_BASE = 201
# `gcs run --heartbeat-timeout`, its start-up limit: ArduCopter arms about 43 s after boot; room for a loaded machine.
HEARTBEAT_TIMEOUT_S = 90.0
# Wall time allowed for `gcs run` beyond the flight itself (boot, take-off, landing), s of vehicle time.
STARTUP_ALLOWANCE_S = 150.0
# Wall-time factor over the nominal flight time before `gcs run` counts as hung (a loaded machine).
WALL_TIME_FACTOR = 2.0
SITL_READY_TIMEOUT_S = 60.0
LOG_TAIL_LINES = 20
MAX_LOSSES_SHOWN = 3  # a table cell names the first few losses and counts the rest


class PeerFlightError(RuntimeError):
    """A flight could not be set up or produced no metrics; the message says which part and why."""


@dataclass(frozen=True, kw_only=True)
class FleetMix:
    """How many vehicles of each kind, in this order along the scenario's vehicles."""

    arducopter: int = 0
    px4: int = 0
    sitl: int = 0

    @property
    def count(self) -> int:
        return self.arducopter + self.px4 + self.sitl

    def kinds(self) -> list[str]:
        """The kind of each vehicle, in scenario order."""
        return ["arducopter"] * self.arducopter + ["px4"] * self.px4 + ["sitl"] * self.sitl

    def __str__(self) -> str:
        parts = [f"{n} {name}" for n, name in ((self.arducopter, "ArduCopter"), (self.px4, "PX4 SIH"),
                                                (self.sitl, "sitl-fleet")) if n]
        return " + ".join(parts) or "no vehicles"


@dataclass(frozen=True, kw_only=True)
class FlightPlan:
    """One flight: the scenario, the vehicles, how fast, and how ``gcs run`` is started.

    Attributes:
        scenario: what to fly.
        mix: the vehicles.
        duration_s: formation time, s (vehicle time).
        speedup: ArduCopter ``--speedup``, PX4 ``--speed`` and ``sitl-fleet --speedup``, one for all (a
            formation of vehicles at different rates is what issue #14 item 2 is about, not this).
        sitl_autopilot: the ``sitl-fleet`` personality, px4 or ardupilot.
        sitl_args: extra ``sitl-fleet`` options (e.g. ``--setpoint-shaping=2.5,5``).
        gcs_delay_s: wall time between starting the vehicles and starting ``gcs run``, s.
        tlog: also keep ``gcs run``'s tlog beside the metrics.
    """

    scenario: Scenario
    mix: FleetMix
    duration_s: float
    speedup: float = 1.0
    sitl_autopilot: str = "px4"
    sitl_args: tuple[str, ...] = ()
    gcs_delay_s: float = 0.0
    tlog: bool = False

    def __post_init__(self) -> None:
        if self.mix.count != self.scenario.vehicle_count:
            raise ValueError(f"scenario {self.scenario.name!r} has {self.scenario.vehicle_count} vehicles, "
                             f"the mix gives {self.mix.count} ({self.mix})")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration must be positive, got {self.duration_s!r}")
        if not (math.isfinite(self.speedup) and self.speedup > 0):
            raise ValueError(f"speedup must be positive, got {self.speedup!r}")


@dataclass(frozen=True, kw_only=True)
class FlightRun:
    """What ``gcs run`` left: its metrics (None: it wrote none), exit status, output and wall time."""

    metrics: dict[str, Any] | None
    returncode: int
    stdout: str
    stderr: str
    wall_time_s: float
    urls: tuple[str, ...]
    tlog_path: Path | None = None


def vehicle_homes(scenario: Scenario) -> list[Home]:
    """Where each vehicle of ``scenario`` boots: on the ground (z = 0) under its initial point, heading north."""
    origin = GeoPoint(lat_deg=scenario.origin.lat_deg, lon_deg=scenario.origin.lon_deg, alt_m=scenario.origin.alt_m)
    ground = np.array(scenario.initial_positions_m, dtype=float)
    ground[:, 2] = 0.0
    lat, lon, alt = enu_to_geodetic(ground, origin)
    return [Home(lat_deg=float(a), lon_deg=float(o), alt_m=float(h)) for a, o, h in zip(lat, lon, alt)]


def _tail(text: str, lines: int = LOG_TAIL_LINES) -> str:
    return "\n".join(text.splitlines()[-lines:])


def _scenario_arg(scenario: Scenario) -> str:
    """How ``gcs run`` and ``sitl-fleet`` are told the scenario: its file, or its packaged name."""
    return scenario.source if Path(scenario.source).is_file() else scenario.name


def _sitl_processes(plan: FlightPlan, homes: Sequence[Home], sysid_base: int) -> list[tuple[list[str], int]]:
    """The ``sitl-fleet`` options and vehicle count of each process: one process for a fleet of
    ``sitl-fleet`` vehicles only (placed by the scenario), else one per vehicle at its home."""
    if plan.mix.sitl == plan.scenario.vehicle_count:
        return [(["--scenario", _scenario_arg(plan.scenario), "--sysid-base", str(sysid_base)], len(homes))]
    return [(["--count", "1", "--sysid-base", str(sysid_base + k),
              "--home", f"{home.lat_deg:.7f},{home.lon_deg:.7f},{home.alt_m:g}"], 1) for k, home in enumerate(homes)]


@contextlib.contextmanager
def _sitl_vehicles(homes: Sequence[Home], *, sysid_base: int, plan: FlightPlan, log_dir: Path) -> Iterator[list[str]]:
    """The ``sitl-fleet`` vehicles at ``homes``; yields their URLs once each process has said it serves.
    Always reaped."""
    processes: list[subprocess.Popen[str]] = []
    urls = []
    try:
        for k, (options, count) in enumerate(_sitl_processes(plan, homes, sysid_base)):
            port = free_udp_base(count)
            log_path = log_dir / f"sitl-{k}.log"
            with open(log_path, "w") as log:
                process = subprocess.Popen(
                    [sys.executable, "-m", "sitl_sim", *options, "--base-port", str(port),
                     "--speedup", f"{plan.speedup:g}", "--autopilot", plan.sitl_autopilot, *plan.sitl_args],
                    stdout=subprocess.PIPE, stderr=log, text=True)
            processes.append(process)
            assert process.stdout is not None
            deadline = time.monotonic() + SITL_READY_TIMEOUT_S
            while "sitl-fleet:" not in process.stdout.readline():
                if process.poll() is not None or time.monotonic() > deadline:
                    raise PeerFlightError(f"sitl-fleet process {k} did not start:\n{_tail(log_path.read_text())}")
            urls += [f"udpout:127.0.0.1:{port + i}" for i in range(count)]
        yield urls
    finally:
        for process in processes:
            reap(process)
            if process.stdout is not None:
                process.stdout.close()


def _wall_timeout_s(plan: FlightPlan) -> float:
    return plan.gcs_delay_s + WALL_TIME_FACTOR * (plan.duration_s + STARTUP_ALLOWANCE_S) / plan.speedup + 60.0


def fly(plan: FlightPlan, *, work_dir: Path) -> FlightRun:
    """Start the vehicles of ``plan``, wait ``plan.gcs_delay_s``, fly ``gcs run`` on them, stop them all.

    Raises:
        benchmarks.peers.PeerNotFound: a real family is asked for and its launcher is missing.
        benchmarks.peers.PeerStartError: a real instance did not start.
        PeerFlightError: a ``sitl-fleet`` vehicle did not start, or ``gcs run`` hung past its wall-time bound.
    """
    homes = vehicle_homes(plan.scenario)
    mix = plan.mix
    metrics_path = work_dir / "metrics.json"
    tlog_path = work_dir / "flight.tlog" if plan.tlog else None
    with PeerSet() as peer_set, contextlib.ExitStack() as stack:
        peers: list[Peer] = []
        if mix.arducopter:
            peers += peer_set.arducopter(mix.arducopter, homes=homes[:mix.arducopter], speedup=plan.speedup,
                                         sysids=[ARDUCOPTER_SYSID_BASE + k for k in range(mix.arducopter)])
        if mix.px4:
            peers += peer_set.px4(mix.px4, homes=homes[mix.arducopter:mix.arducopter + mix.px4], speed=plan.speedup)
        sitl_urls = stack.enter_context(_sitl_vehicles(homes[mix.arducopter + mix.px4:], sysid_base=SITL_SYSID_BASE,
                                                       plan=plan, log_dir=work_dir)) if mix.sitl else []
        urls = tuple(p.url for p in peers) + tuple(sitl_urls)
        time.sleep(plan.gcs_delay_s)
        argv = [sys.executable, "-m", "gcs", "run", _scenario_arg(plan.scenario), "--connect", *urls,
                "--duration", f"{plan.duration_s:g}", "--metrics-json", str(metrics_path), "--no-dashboard",
                "--heartbeat-timeout", f"{HEARTBEAT_TIMEOUT_S:g}"]
        if tlog_path is not None:
            argv += ["--tlog", str(tlog_path)]
        start = time.monotonic()
        process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            stdout, stderr = process.communicate(timeout=_wall_timeout_s(plan))
        except subprocess.TimeoutExpired:
            reap(process)
            stdout, stderr = process.communicate()
            raise PeerFlightError(f"gcs run did not finish within {_wall_timeout_s(plan):.0f} s of wall time:\n"
                                  f"{_tail(stderr)}") from None
        finally:
            reap(process)
        wall = time.monotonic() - start
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else None
    return FlightRun(metrics=metrics, returncode=process.returncode, stdout=stdout, stderr=stderr,
                     wall_time_s=wall, urls=urls, tlog_path=tlog_path)


def deviation_from_offline_m(flight: dict[str, Any], offline: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Each vehicle's largest distance from its offline position over the flight, m, and when, s.

    The offline trajectory is interpolated (linearly, per coordinate) to the flight's sample times
    up to the end of the shorter run; samples where a vehicle was inactive do not count for it.

    Raises:
        gcs.paper.flight_analysis.AnalysisError: a run has no trajectory, or the fleets differ.
    """
    ours, theirs = Track.from_metrics(flight), Track.from_metrics(offline)
    if ours.vehicles != theirs.vehicles:
        raise AnalysisError(f"the flight has {ours.vehicles} vehicles, the offline run {theirs.vehicles}")
    keep = ours.t_s <= theirs.t_s[-1] + 1e-9
    t = ours.t_s[keep]
    expected = np.stack([np.stack([np.interp(t, theirs.t_s, theirs.pos_m[:, i, k]) for k in range(3)], axis=-1)
                         for i in range(theirs.vehicles)], axis=1)
    distance = np.linalg.norm(ours.pos_m[keep] - expected, axis=2)
    active = np.array([s["active"] for s in flight["trajectory"]], dtype=bool)[keep] \
        if all("active" in s for s in flight["trajectory"]) else np.ones_like(distance, dtype=bool)
    distance = np.where(active, distance, -np.inf)
    worst = distance.argmax(axis=0)
    largest = distance.max(axis=0)
    return np.where(np.isfinite(largest), largest, np.nan), np.where(np.isfinite(largest), t[worst], np.nan)


@dataclass(frozen=True, kw_only=True)
class FlightComparison:
    """A flight beside its offline run.

    Attributes:
        kinds: each vehicle's kind (arducopter, px4, sitl).
        figures: (name, flight value, offline value, unit) rows; None where a run has none.
        deviation_m: each vehicle's largest distance from its offline position, m.
        deviation_at_s: when it was reached, s since the formation start.
        kept: the properties the flight must keep (safety, clearance, vehicles, gcs run).
        flight_checks, offline_checks: the reproduction's checks of each run.
    """

    kinds: tuple[str, ...]
    figures: tuple[tuple[str, float | None, float | None, str], ...]
    deviation_m: np.ndarray
    deviation_at_s: np.ndarray
    kept: RunVerdict
    flight_checks: RunVerdict
    offline_checks: RunVerdict
    notes: tuple[str, ...] = field(default=())

    @property
    def passed(self) -> bool:
        return self.kept.passed


def _reproduction_group(scenario: Scenario):
    case = next((c for c in CASES if c.scenario == scenario.name), None)
    return group_of(case.group) if case is not None else None


def _reproduction_checks(scenario: Scenario, metrics: dict[str, Any]) -> RunVerdict:
    group = _reproduction_group(scenario)
    if group is None:
        return RunVerdict(())
    return check_run(group, scenario, summarise(metrics))


def kept_properties(scenario: Scenario, run: FlightRun) -> RunVerdict:
    """The properties the flight must keep: no pair under the safety distance, no vehicle inside the
    obstacle clearance, no vehicle lost or released, ``gcs run`` exiting 0 with metrics."""
    m = run.metrics
    said = run.stderr.strip().splitlines()[-1:] if run.returncode else []
    checks = [Check(name="gcs run", passed=run.returncode == 0 and m is not None,
                    detail=f"exit status {run.returncode}" + ("" if m is not None else ", no metrics")
                    + "".join(f": {line}" for line in said))]
    if m is None:
        return RunVerdict(tuple(checks))
    pair, safety = m.get("min_pair_distance_m"), scenario.safety_distance_m
    if scenario.vehicle_count > 1:
        checks.append(Check(name="safety", passed=pair is not None and pair >= safety, measured=pair, bound=safety,
                            detail=f"closest pair {_fmt(pair)} m vs {safety:g} m"))
    if scenario.obstacles.count:
        gap, clearance = m.get("min_obstacle_distance_m"), scenario.min_obstacle_clearance_m
        checks.append(Check(name="clearance", passed=gap is not None and gap >= clearance, measured=gap,
                            bound=clearance, detail=f"closest obstacle {_fmt(gap)} m vs {clearance:g} m"))
    lost = [e for e in m.get("events", []) if e.get("event") == "lost"]
    released = m.get("released", {})
    losses = [f"vehicle {e['vehicle']} lost at {e['t_s']:.1f} s" for e in lost]
    if len(losses) > MAX_LOSSES_SHOWN:
        losses[MAX_LOSSES_SHOWN:] = [f"{len(losses) - MAX_LOSSES_SHOWN} more losses"]
    detail = ("; ".join(losses + [f"{name} released: {why}" for name, why in released.items()])
              or "none lost or released")
    checks.append(Check(name="vehicles", passed=not lost and not released, measured=float(len(lost) + len(released)),
                        detail=detail))
    return RunVerdict(tuple(checks))


def compare(plan: FlightPlan, run: FlightRun, offline: dict[str, Any]) -> FlightComparison:
    """The figures of ``run`` beside ``offline`` (a :func:`gcs.offline.simulate` metrics dict)."""
    kinds = tuple(plan.mix.kinds())
    kept = kept_properties(plan.scenario, run)
    offline_checks = _reproduction_checks(plan.scenario, offline)
    m = run.metrics
    if m is None or not m.get("trajectory"):
        nan = np.full(len(kinds), np.nan)
        return FlightComparison(kinds=kinds, figures=(), deviation_m=nan, deviation_at_s=nan, kept=kept,
                                flight_checks=RunVerdict(()), offline_checks=offline_checks)
    ours, theirs = summarise(m), summarise(offline)
    figures = (
        ("formation time", m.get("sim_time_s"), offline.get("sim_time_s"), "s"),
        ("closest pair", ours.min_pair_m, theirs.min_pair_m, "m"),
        ("closest obstacle", ours.min_obstacle_m, theirs.min_obstacle_m, "m"),
        ("largest tilt", ours.max_tilt_deg, theirs.max_tilt_deg, "deg"),
        ("settled at", ours.settled_s, theirs.settled_s, "s"),
        ("leader-target at the end", ours.leader_target_final_m, theirs.leader_target_final_m, "m"),
        ("leader within 1 m from", ours.reached_s, theirs.reached_s, "s"),
    )
    deviation, at = deviation_from_offline_m(m, offline)
    notes = []
    gaps = m.get("setpoint_gap_warnings")
    if gaps:
        notes.append(f"{len(gaps)} setpoint gap warning(s)")
    return FlightComparison(kinds=kinds, figures=figures, deviation_m=deviation, deviation_at_s=at, kept=kept,
                            flight_checks=_reproduction_checks(plan.scenario, m), offline_checks=offline_checks,
                            notes=tuple(notes))


def _fmt(value: float | None, digits: int = 2) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def tables(plan: FlightPlan, run: FlightRun, comparison: FlightComparison, *, baseline: str = "offline") -> list[Table]:
    """The comparison as tables: figures, each vehicle's deviation, the properties and checks; ``baseline``
    names the run compared with."""
    title = (f"{plan.scenario.name} on {plan.mix} at {plan.speedup:g}x, {plan.duration_s:g} s "
             f"({run.wall_time_s:.0f} s wall)")
    figures = Table(title, ["figure", "flight", baseline, "unit"])
    figures.rows = [[name, _fmt(a), _fmt(b), unit] for name, a, b, unit in comparison.figures]
    figures.notes = list(comparison.notes)
    deviation = Table(f"Largest distance from the position in the {baseline} run",
                      ["vehicle", "kind", "link", "distance m", "at s"])
    for i, (kind, d, t) in enumerate(zip(comparison.kinds, comparison.deviation_m, comparison.deviation_at_s)):
        deviation.rows.append([str(i), kind, run.urls[i] if i < len(run.urls) else "—", _fmt(d), _fmt(t, 0)])
    kept = Table("Properties the flight must keep", ["property", "held", "detail"])
    kept.rows = [[c.name, "yes" if c.passed else "NO", c.detail] for c in comparison.kept.checks]
    result = [figures, deviation, kept]
    if comparison.flight_checks.checks:
        offline = {c.name: c for c in comparison.offline_checks.checks}
        checks = Table("The reproduction's checks (gcs.paper.verdicts.check_run)",
                       ["check", "flight", baseline, "flight detail"])
        for c in comparison.flight_checks.checks:
            other = offline.get(c.name)
            checks.rows.append([c.name, "yes" if c.passed else "no",
                                "—" if other is None else ("yes" if other.passed else "no"), c.detail])
        result.append(checks)
    return result


def _mix_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper-three-continuous", help="scenario name or .toml path")
    parser.add_argument("--arducopter", type=int, default=0, metavar="N", help="real ArduCopter SITL vehicles (first)")
    parser.add_argument("--px4", type=int, default=0, metavar="N", help="real PX4 SIH vehicles (next)")
    parser.add_argument("--sitl", type=int, default=0, metavar="N", help="sitl-fleet vehicles (last)")
    parser.add_argument("--sitl-autopilot", choices=("px4", "ardupilot"), default="px4",
                        help="the sitl-fleet personality (default px4)")
    parser.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                        help="an extra sitl-fleet option, e.g. --sitl-arg=--setpoint-shaping=2.5,5 (repeatable)")
    parser.add_argument("--duration", type=float, metavar="S", help="formation time, s (default: the scenario's)")
    parser.add_argument("--speedup", type=float, default=1.0, help="every vehicle's speed-up (default 1)")
    parser.add_argument("--gcs-delay", type=float, default=0.0, metavar="S",
                        help="wall time from starting the vehicles to starting gcs run (default 0: together)")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="keep the flight's metrics, tlog and logs in this directory")
    parser.add_argument("--metrics-out", type=Path, metavar="PATH", help="write the comparison as JSON here")
    parser.add_argument("--against", type=Path, metavar="METRICS",
                        help="compare with the flight of this metrics JSON (e.g. a firmware flight's metrics.json "
                             "kept by --keep) instead of the offline run")


def comparison_json(plan: FlightPlan, run: FlightRun, comparison: FlightComparison) -> dict[str, Any]:
    """The comparison as a JSON-able dict (figures, deviations, properties)."""
    return {"scenario": plan.scenario.name, "mix": str(plan.mix), "speedup": plan.speedup,
            "duration_s": plan.duration_s, "wall_time_s": run.wall_time_s, "kinds": list(comparison.kinds),
            "figures": {name: {"flight": a, "offline": b, "unit": unit} for name, a, b, unit in comparison.figures},
            "deviation_m": [None if math.isnan(d) else float(d) for d in comparison.deviation_m],
            "kept": {c.name: c.passed for c in comparison.kept.checks},
            "checks": {c.name: c.passed for c in comparison.flight_checks.checks}}


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI: fly, compare, print the tables; 0 when the properties held, 1 when one broke, 2 on an error."""
    from benchmarks.peers import PeerNotFound, PeerStartError
    from gcs.scenarios.scenario import ScenarioError

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    _mix_arguments(parser)
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        plan = FlightPlan(scenario=scenario, mix=FleetMix(arducopter=args.arducopter, px4=args.px4, sitl=args.sitl),
                          duration_s=args.duration or scenario.duration_s, speedup=args.speedup,
                          sitl_autopilot=args.sitl_autopilot, sitl_args=tuple(args.sitl_arg),
                          gcs_delay_s=args.gcs_delay, tlog=args.keep is not None)
        print(machine(), flush=True)
        baseline = (json.loads(args.against.read_text()) if args.against is not None
                    else simulate(scenario, duration_s=plan.duration_s).metrics)
        with contextlib.ExitStack() as stack:
            if args.keep is not None:
                args.keep.mkdir(parents=True, exist_ok=True)
                work_dir = args.keep
            else:
                work_dir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="peer-formation-")))
            run = fly(plan, work_dir=work_dir)
    except (ScenarioError, ValueError, OSError, PeerNotFound, PeerStartError, PeerFlightError) as exc:
        print(f"peer_formation: error: {exc}", file=sys.stderr)
        return 2
    comparison = compare(plan, run, baseline)
    for table in tables(plan, run, comparison, baseline="--against" if args.against else "offline"):
        print()
        print(table.text(), flush=True)
    if args.metrics_out is not None:
        args.metrics_out.write_text(json.dumps(comparison_json(plan, run, comparison), indent=1))
    if not comparison.passed:
        print(f"\npeer_formation: broke: {', '.join(c.name for c in comparison.kept.failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
