"""Offline paper runs: the properties the paper claims, at the paper's parameters."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from gcs.scenarios.scenario import load_scenario
from gcs.offline.simulate import SimulationError, position_loop_gains, simulate, start_positions_m
from gcs.paper.dynamics import regulator_lag


@functools.cache
def run(name: str, model: str = "point-mass") -> dict:
    """Full-duration metrics, computed once per session and scenario."""
    return simulate(load_scenario(name), model=model).metrics


@pytest.mark.parametrize("name", ["paper-case1", "paper-case2"])
def test_leader_alone_reaches_the_target(name):
    m = run(name)
    assert m["sim_time_s"] == load_scenario(name).duration_s
    assert m["leader_target_distance_final_m"] < 1.0


@pytest.mark.parametrize("name", ["paper-three-continuous", "paper-seven-continuous"])
def test_swarm_keeps_its_distances_settles_and_tracks(name):
    scenario = load_scenario(name)
    m = run(name)
    assert m["sim_time_s"] == scenario.duration_s
    assert m["min_pair_distance_m"] >= scenario.safety_distance_m
    assert m["min_obstacle_distance_m"] >= scenario.min_obstacle_clearance_m
    assert m["formation_settled_time_s"] is not None
    assert m["formation_settled_time_s"] < 0.9 * scenario.duration_s
    assert m["leader_target_distance_final_m"] < 1.0
    assert m["max_altitude_error_m"] == 0.0  # the planar reference never leaves z_d


def test_point_mass_counts_and_trajectory():
    scenario = load_scenario("paper-three-continuous")
    m = run("paper-three-continuous")
    ticks = round(scenario.duration_s * 20.0)
    assert m["setpoints_sent"] == 3 * ticks
    assert m["telemetry_received"] == 3 * (ticks + 1)
    assert len(m["trajectory"]) == int(scenario.duration_s) + 1
    assert m["model"] == "point-mass" and m["rate_hz"] == 20.0


def test_start_positions():
    swarm = load_scenario("paper-seven")
    start = start_positions_m(swarm)
    np.testing.assert_array_equal(start[:, :2], swarm.initial_positions_m[:, :2])
    assert np.all(start[:, 2] == swarm.z_d_m)  # hovering after takeoff
    np.testing.assert_array_equal(start_positions_m(load_scenario("paper-case1")), [[0, 0, 0]])


def test_bad_settings_raise():
    scenario = load_scenario("paper-case1")
    with pytest.raises(SimulationError, match="duration"):
        simulate(scenario, duration_s=0.0, model="point-mass")
    with pytest.raises(SimulationError, match="rate"):
        simulate(scenario, duration_s=1.0, rate_hz=-1.0, model="point-mass")
    with pytest.raises(SimulationError, match="model"):
        simulate(scenario, duration_s=1.0, model="glider")  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="setpoint form"):
        simulate(scenario, duration_s=1.0, setpoints="velocity")  # type: ignore[arg-type]


def test_quadrotor_short_run_tracks_the_reference():
    scenario = load_scenario("paper-seven-continuous")
    quad = simulate(scenario, duration_s=30.0, model="quadrotor").metrics
    point = simulate(scenario, duration_s=30.0, model="point-mass").metrics
    assert quad["max_tilt_deg"] is not None and quad["max_tilt_deg"] < 35.0
    assert point["max_tilt_deg"] is None
    end_quad = np.array(quad["trajectory"][-1]["pos_m"])
    end_point = np.array(point["trajectory"][-1]["pos_m"])
    assert np.abs(end_quad - end_point).max() < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-three-continuous", "paper-seven-continuous"])
def test_swarm_with_quadrotors(name):
    scenario = load_scenario(name)
    m = run(name, "quadrotor")
    assert m["min_pair_distance_m"] >= scenario.safety_distance_m
    assert m["min_obstacle_distance_m"] >= scenario.min_obstacle_clearance_m
    assert m["formation_settled_time_s"] is not None
    assert m["formation_settled_time_s"] < 0.9 * scenario.duration_s
    assert m["leader_target_distance_final_m"] < 1.0
    assert m["max_altitude_error_m"] < 0.5
    assert m["max_tilt_deg"] < 35.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-case1", "paper-case2"])
def test_leader_alone_with_a_quadrotor(name):
    assert run(name, "quadrotor")["leader_target_distance_final_m"] < 1.0


def test_position_setpoints_lag_the_moving_target_case_as_eq_37_predicts():
    """Case 2 (target at 0.36 m/s) on the quadrotor: the paper's position-only form leaves the set-point
    regulator's lag (λ3+λ4)v/(1+λ3λ4), the default form's feed-forward none; the leader ends on the
    target either way (the law acts on the measured position)."""
    scenario = load_scenario("paper-case2")
    full = simulate(scenario, model="quadrotor").metrics
    position = simulate(scenario, model="quadrotor", setpoints="position").metrics
    assert (full["setpoints"], position["setpoints"]) == ("full", "position")
    speed = float(np.linalg.norm(scenario.target.velocity_mps(0.0)))
    for m in (full, position):
        assert m["leader_setpoint_speed_mps"] == pytest.approx(speed, abs=0.005)  # the last 100 s are steady
        assert m["leader_target_distance_final_m"] < 0.05
    predicted = regulator_lag(*position_loop_gains(), speed, 1.0 / full["rate_hz"])
    assert position["leader_setpoint_lag_m"] > full["leader_setpoint_lag_m"] + 0.3
    assert position["leader_setpoint_lag_m"] == pytest.approx(predicted.expected_m(feed_forward=False), abs=0.02)
    assert full["leader_setpoint_lag_m"] == pytest.approx(predicted.expected_m(feed_forward=True), abs=0.005)


def test_a_point_mass_is_where_its_setpoint_is_in_either_form():
    scenario = load_scenario("paper-case2")
    runs = [simulate(scenario, duration_s=60.0, model="point-mass", setpoints=form).metrics
            for form in ("full", "position")]
    assert runs[0]["trajectory"] == runs[1]["trajectory"]
    assert runs[0]["leader_setpoint_lag_m"] == runs[1]["leader_setpoint_lag_m"] == 0.0
