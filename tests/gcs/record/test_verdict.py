"""A flight's verdict from its metrics: each property judged, a failure named."""
from __future__ import annotations

import copy

from gcs.record.verdict import CHECKS, describe_failures, judge

CLEAN = {
    "model": "mavlink", "sim_time_s": 300.0, "planned_time_s": 300.0,
    "min_pair_distance_m": 19.7, "safety_distance_m": 10.0,
    "min_obstacle_distance_m": 26.5, "min_obstacle_clearance_m": 15.0,
    "trajectory": [{"t_s": 0.0, "active": [True, True, True]}, {"t_s": 300.0, "active": [True, True, True]}],
    "events": [], "released": {},
    "lag": {"ticks": 6000, "late_ticks": 300, "behind_windows": 2, "worst_s": 0.05, "setpoint_gaps_beyond_timeout": 0},
}


def with_(**changes) -> dict:
    m = copy.deepcopy(CLEAN)
    m.update(changes)
    return m


def test_a_clean_flight_passes_every_check():
    verdict = judge(CLEAN)
    assert verdict["passed"] and verdict["failed"] == []
    assert tuple(verdict["checks"]) == CHECKS  # every check, in the documented order
    assert describe_failures(verdict) == ""


def test_each_broken_property_is_named():
    cases = {
        "safety_distance": with_(min_pair_distance_m=9.9),
        "obstacle_clearance": with_(min_obstacle_distance_m=14.0),
        "flew_to_end": with_(sim_time_s=120.0),
        "none_lost": with_(events=[{"t_s": 50.0, "event": "lost", "vehicle": 2, "system_id": 3},
                                   {"t_s": 52.0, "event": "rejoined", "vehicle": 2, "system_id": 3}]),
        "none_released": with_(released={"udpout:127.0.0.1:14540 (system 1)": "disarmed"}),
        "lag": with_(lag={"ticks": 6000, "late_ticks": 600, "behind_windows": 12, "worst_s": 0.1,
                          "setpoint_gaps_beyond_timeout": 0}),
        "lag ": with_(lag={"ticks": 6000, "late_ticks": 0, "behind_windows": 0, "worst_s": 0.0,
                           "setpoint_gaps_beyond_timeout": 1}),
    }
    for case, metrics in cases.items():
        name = case.strip()  # "lag " is the second way to fail lag
        verdict = judge(metrics)
        assert verdict["failed"] == [name], (case, verdict)
        assert describe_failures(verdict).startswith(name)
    assert "600 of 6000 ticks late" in describe_failures(judge(cases["lag"]))
    assert "vehicles 2 lost" in describe_failures(judge(cases["none_lost"]))
    assert "closest pair 9.90 m < 10 m" in describe_failures(judge(cases["safety_distance"]))


def test_a_vehicle_inactive_at_the_end_did_not_fly_to_it():
    m = with_(trajectory=[{"t_s": 300.0, "active": [True, False, True]}])
    verdict = judge(m)
    assert verdict["failed"] == ["flew_to_end"]
    assert "vehicles 1 inactive at the end" in describe_failures(verdict)


def test_an_offline_run_is_judged_on_what_it_has():
    offline = {k: v for k, v in CLEAN.items() if k not in ("events", "released", "lag")} | {"model": "quadrotor"}
    assert set(judge(offline)["checks"]) == {"safety_distance", "obstacle_clearance", "flew_to_end"}
    no_obstacles = with_(min_obstacle_distance_m=None)
    assert judge(no_obstacles)["checks"]["obstacle_clearance"]["passed"]
