"""The formation flown by ``gcs run`` on real firmware (``benchmarks.peer_formation``): paper-three-continuous
on three ArduCopter, on three PX4 SIH, and on one of each beside a ``sitl-fleet`` vehicle.

Each flight keeps the scenario's properties (no pair under its safety distance, no vehicle inside its
obstacle clearance, none lost or released, ``gcs run`` exiting 0) and stays within a stated distance
of the offline run of the same scenario. ``gcs run`` starts together with the vehicles (it waits for
them, #14 item 1). Durations are shorter than the scenario's so that the file fits in about 6 min of
wall time here (ArduCopter 1 min at 4x, PX4 2.5 min and the mixed fleet 3 min at 1x): the first 100 s
hold the start, the members' approach and the closest pass by the first obstacle (26.5 m,
between 90 and 100 s offline), where the paths of the firmware and of the offline run part if they do. Skipped,
saying why, when a launcher is missing.
"""
from __future__ import annotations

import pytest

from benchmarks.peer_formation import FleetMix, FlightPlan, compare, fly
from benchmarks.peers import PeerNotFound, find_launcher
from gcs.offline.simulate import simulate
from gcs.scenarios.scenario import load_scenario

SCENARIO = load_scenario("paper-three-continuous")

# Bounds on each vehicle's largest distance from its offline position, by kind, measured here with
# `python -m benchmarks.peer_formation` as each test flies (the commands below). The paths part by
# what the law integrates: PX4 SIH tracks its setpoints within 0.3 m (its velocity estimate is
# 0.29 m/s off the derivative of its position, and its controller flies on it), ArduCopter and
# sitl-fleet within a few cm; take-off ends a few cm (ArduCopter) to 0.5 m (PX4, whose ground z drifts
# between boots) off z_d, where the offline run starts. A bound is two to three times the largest
# distance measured, so that a run on a loaded machine passes, and below what the law fed the autopilots'
# velocity estimates gave over the first 100 s (ArduCopter 1.75-2.03 m, PX4 3.89-6.46 m), so that fails.
BOUND_M = {
    "arducopter": 0.5,  # --arducopter 3 --duration 150 --speedup 4: 0.09-0.18 m; mixed: 0.06 m
    "px4": 2.0,  # --px4 3 --duration 100: 0.85-1.08 m; mixed: 0.86 m
    "sitl": 0.5,  # --arducopter 1 --px4 1 --sitl 1 --duration 100: 0.12 m
}


def _needs(*families: str) -> None:
    for family in families:
        try:
            find_launcher(family)  # type: ignore[arg-type]
        except PeerNotFound as exc:
            pytest.skip(str(exc))


def _fly_and_check(plan: FlightPlan, work_dir) -> None:
    run = fly(plan, work_dir=work_dir)
    comparison = compare(plan, run, simulate(plan.scenario, duration_s=plan.duration_s).metrics)
    assert comparison.passed, [c.detail for c in comparison.kept.failed]
    assert run.metrics is not None and run.metrics["sim_time_s"] == pytest.approx(plan.duration_s, abs=0.1)
    worst = [(kind, round(float(d), 2)) for kind, d in zip(comparison.kinds, comparison.deviation_m)]
    assert all(d <= BOUND_M[kind] for kind, d in worst), f"largest distance from the offline run, m: {worst}"


def test_three_arducopter_fly_the_formation_of_the_offline_run(tmp_path) -> None:
    _needs("arducopter")
    # 4x: three instances and the ground station keep up here (the seven-vehicle case does not, see
    # the report of #14); 150 s of formation in about 60 s of wall time.
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(arducopter=3), duration_s=150.0, speedup=4.0)
    _fly_and_check(plan, tmp_path)


def test_three_px4_fly_the_formation_of_the_offline_run(tmp_path) -> None:
    _needs("px4")
    # 1x: three PX4 SIH at --speed 5 need more than the two cores here and then run at rates of their own.
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(px4=3), duration_s=100.0, speedup=1.0)
    _fly_and_check(plan, tmp_path)


def test_arducopter_px4_and_sitl_fleet_fly_one_formation(tmp_path) -> None:
    _needs("arducopter", "px4")
    # 1x: at 2x the PX4 instance ran 12% slower than the others here and the ground station stopped the
    # run (the clocks disagree, #14 item 2); every vehicle of one formation must keep one rate.
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(arducopter=1, px4=1, sitl=1), duration_s=100.0, speedup=1.0)
    _fly_and_check(plan, tmp_path)
