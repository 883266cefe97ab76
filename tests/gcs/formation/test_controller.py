"""The formation tick: the offline run's numerics, formation time, inactive vehicles."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.formation.controller import ControllerNotStarted, FormationController
from gcs.record.metrics import MetricsRecorder
from gcs.scenarios.scenario import load_scenario
from gcs.offline.simulate import simulate, start_positions_m


def _point_mass_run(name: str, duration_s: float, rate_hz: float) -> dict:
    """The offline point-mass loop, written with the controller."""
    scenario = load_scenario(name)
    controller = FormationController(scenario, rate_hz=rate_hz)
    pos = start_positions_m(scenario)
    vel = np.zeros_like(pos)
    n = scenario.vehicle_count
    active = np.ones(n, dtype=bool)
    recorder = MetricsRecorder(scenario=scenario.name, vehicles=n, z_d_m=scenario.z_d_m)
    controller.start(0.0, pos, vel)
    ticks = round(duration_s * rate_hz)
    for k in range(ticks + 1):
        t = k * controller.dt_s
        recorder.count_telemetry(n)
        recorder.record(t, pos, target_pos_m=controller.target_pos_m(t), leader=scenario.leader, active=active,
                        obstacle_pos_m=controller.obstacle_pos_m(t))
        if k == ticks:
            break
        setpoints = controller.tick(t, pos, active)
        recorder.count_setpoints(n)
        pos = setpoints.pos_m
    return recorder.result()


@pytest.mark.parametrize("name", ["paper-three-continuous", "paper-case1"])
def test_controller_reproduces_the_offline_run_exactly(name):
    offline = simulate(load_scenario(name), duration_s=60.0, model="point-mass", rate_hz=20.0).metrics
    ours = _point_mass_run(name, 60.0, 20.0)
    assert [e["pos_m"] for e in ours["trajectory"]] == [e["pos_m"] for e in offline["trajectory"]]
    for key in ("leader_target_distance_final_m", "min_pair_distance_m", "min_obstacle_distance_m",
                "setpoints_sent", "telemetry_received"):
        assert ours[key] == offline[key]


def test_formation_time_is_measured_from_the_start():
    scenario = load_scenario("paper-three-continuous")
    pos = start_positions_m(scenario)
    vel = np.zeros_like(pos)
    active = np.ones(scenario.vehicle_count, dtype=bool)
    late, early = FormationController(scenario), FormationController(scenario)
    late.start(1000.0, pos, vel)
    early.start(0.0, pos, vel)
    np.testing.assert_array_equal(late.target_pos_m(1000.0), scenario.target.position_m(0.0))
    a = late.tick(1000.0 + 40.0, pos, active)
    b = early.tick(40.0, pos, active)
    np.testing.assert_allclose(a.pos_m, b.pos_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.acc_mps2, b.acc_mps2, rtol=0, atol=1e-9)


def test_inactive_vehicle_is_held_and_planar_stays_at_z_d():
    scenario = load_scenario("paper-three-continuous")
    controller = FormationController(scenario, rate_hz=10.0)
    pos = start_positions_m(scenario)
    pos[:, 2] += 0.4  # measured slightly high: the planar reference stays at z_d
    controller.start(0.0, pos, np.zeros_like(pos))
    active = np.array([True, False, True])
    for k in range(50):
        setpoints = controller.tick(k * controller.dt_s, pos, active)
    np.testing.assert_allclose(setpoints.pos_m[1], [pos[1, 0], pos[1, 1], scenario.z_d_m])
    np.testing.assert_array_equal(setpoints.vel_mps[1], 0.0)
    assert np.all(setpoints.pos_m[:, 2] == scenario.z_d_m)
    assert np.linalg.norm(setpoints.vel_mps[0]) > 0.0


def test_tick_before_start_and_bad_input_raise():
    scenario = load_scenario("paper-case1")
    controller = FormationController(scenario)
    with pytest.raises(ControllerNotStarted):
        controller.tick(0.0, np.zeros((1, 3)), np.ones(1, dtype=bool))
    with pytest.raises(ValueError, match="1, 3"):
        controller.start(0.0, np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="rate_hz"):
        FormationController(scenario, rate_hz=0.0)


WARM_UP_CHECK = """
import numba, numpy as np
from gcs.formation import law as formation
from gcs.formation import potential
from gcs.formation import reference
from gcs.formation.controller import FormationController, warm_up
from gcs.scenarios.scenario import load_scenario
kernels = [d for m in (formation, potential, reference) for d in vars(m).values()
           if isinstance(d, numba.core.registry.CPUDispatcher)]
compiled = lambda: {k.__name__: tuple(k.signatures) for k in kernels if k.signatures}
before = compiled()
scenario = load_scenario("paper-seven-continuous")
warm_up(scenario)
after_warm_up = compiled()
flight = FormationController(scenario)
pos = scenario.initial_positions_m + [3.0, -2.0, 10.0]
flight.start(0.0, pos, np.ones_like(pos))
flight.tick(0.05, pos, np.ones(len(pos), dtype=bool), leader=1)
print(len(kernels), len(before), len(after_warm_up), compiled() == after_warm_up)
"""


def test_warm_up_compiles_everything_a_flights_first_tick_needs():
    """gcs run warms up before connecting: a kernel compiled in the first formation tick would stall
    the setpoints for seconds on a fresh install, past every vehicle's setpoint timeout."""
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", WARM_UP_CHECK], capture_output=True, text=True, timeout=300, check=True)
    kernels, before, after_warm_up, unchanged = out.stdout.split()
    assert int(after_warm_up) > int(before) and unchanged == "True", out.stdout


def test_the_law_damps_the_reference_velocities_not_the_vehicles_estimates():
    """The damping terms of (13)/(24) act on v_ref: a vehicle's velocity estimate (PX4 SIH's is 0.29 m/s off
    the derivative of its own position) never reaches the law, only its measured position does."""
    from gcs.formation.law import formation_forces

    scenario = load_scenario("paper-seven-continuous")
    controller = FormationController(scenario)
    pos = start_positions_m(scenario)
    vel = np.tile([0.4, -0.3, 0.0], (scenario.vehicle_count, 1))
    active = np.ones(scenario.vehicle_count, dtype=bool)
    controller.start(0.0, pos, vel)
    v_ref = controller.reference.vel_mps
    setpoints = controller.tick(0.0, pos, active)
    force = formation_forces(pos, v_ref, leader=scenario.leader, active=active,
                             target_pos_m=scenario.target.position_m(0.0), target_vel_mps=scenario.target.velocity_mps(0.0),
                             obstacle_pos_m=scenario.obstacles.position_m(0.0),
                             obstacle_vel_mps=scenario.obstacles.velocity_mps(0.0), params=scenario.field,
                             planar=scenario.planar)
    expected = force / scenario.field.mass_kg
    expected[:, 2] = 0.0  # planar
    np.testing.assert_allclose(setpoints.acc_mps2, expected, rtol=1e-12, atol=1e-12)
