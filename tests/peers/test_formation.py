"""The formation flown by ``gcs run`` on real firmware (``benchmarks.peer_formation``): paper-three-continuous
on three ArduCopter, on three PX4 SIH, and on one of each beside a ``sitl-fleet`` vehicle.

Each flight keeps the scenario's properties (no pair under its safety distance, no vehicle inside its
obstacle clearance, none lost or released, ``gcs run`` exiting 0) and stays within a stated distance
of the offline run of the same scenario. ``gcs run`` starts together with the vehicles (it waits for
them, #14 item 1). Durations are shorter than the scenario's so that the file fits in about 6 min of
wall time here; the first 150 s hold the gathering and the first obstacle pass, where the paths of
the firmware and of the offline run part if they do. Skipped, saying why, when a launcher is missing.
"""
from __future__ import annotations

import pytest

from benchmarks.peer_formation import FleetMix, FlightPlan, compare, fly
from benchmarks.peers import PeerNotFound, find_launcher
from gcs.offline.simulate import simulate
from gcs.scenarios.scenario import load_scenario

SCENARIO = load_scenario("paper-three-continuous")

# Bounds on every vehicle's largest distance from its offline position, measured here with
# `python -m benchmarks.peer_formation` (the commands beside each): the law integrates small
# differences (an autopilot's tracking error of a few cm, its take-off ending a few cm off z_d,
# the formation starting at the measured positions), so the paths part by metres, not cm; the
# bounds are about 1.5x the largest distance measured, so that a run on a loaded machine passes
# and a broken one (the law fed PX4's velocity estimate: 6-10 m at 300 s) fails.
ARDUCOPTER_BOUND_M = 1.5  # --arducopter 3 --duration 150 --speedup 4: 0.55-0.87 m
PX4_BOUND_M = 2.5  # --px4 3 --duration 150: 0.98-1.54 m
MIXED_BOUND_M = 2.0  # --arducopter 1 --px4 1 --sitl 1 --duration 150 --speedup 2: 0.63-1.21 m


def _needs(*families: str) -> None:
    for family in families:
        try:
            find_launcher(family)  # type: ignore[arg-type]
        except PeerNotFound as exc:
            pytest.skip(str(exc))


def _fly_and_check(plan: FlightPlan, bound_m: float, work_dir) -> None:
    run = fly(plan, work_dir=work_dir)
    comparison = compare(plan, run, simulate(plan.scenario, duration_s=plan.duration_s).metrics)
    assert comparison.passed, [c.detail for c in comparison.kept.failed]
    assert run.metrics is not None and run.metrics["sim_time_s"] == pytest.approx(plan.duration_s, abs=0.1)
    worst = {kind: round(float(d), 2) for kind, d in zip(comparison.kinds, comparison.deviation_m)}
    assert (comparison.deviation_m <= bound_m).all(), f"largest distance from the offline run, m: {worst}"


def test_three_arducopter_fly_the_formation_of_the_offline_run(tmp_path) -> None:
    _needs("arducopter")
    # 4x: three instances and the ground station keep up here (the seven-vehicle case does not, see
    # the report of #14); 150 s of formation in about 60 s of wall time.
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(arducopter=3), duration_s=150.0, speedup=4.0)
    _fly_and_check(plan, ARDUCOPTER_BOUND_M, tmp_path)


def test_three_px4_fly_the_formation_of_the_offline_run(tmp_path) -> None:
    _needs("px4")
    # 1x: three PX4 SIH at --speed 5 need more than the two cores here and then run at rates of their own.
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(px4=3), duration_s=150.0, speedup=1.0)
    _fly_and_check(plan, PX4_BOUND_M, tmp_path)


def test_arducopter_px4_and_sitl_fleet_fly_one_formation(tmp_path) -> None:
    _needs("arducopter", "px4")
    # One PX4 instance holds 2x here (one instance: 3.8x for --speed 4, peers README).
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(arducopter=1, px4=1, sitl=1), duration_s=150.0, speedup=2.0)
    _fly_and_check(plan, MIXED_BOUND_M, tmp_path)
