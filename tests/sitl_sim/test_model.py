"""The quadrotor model of eq. (32)-(35): hover, mixer, vectorisation, RK4 order."""
import math

import numpy as np
import pytest

from sitl_sim.model import derivatives, mixer, rk4_step, rotor_speeds
from sitl_sim.quad_params import QuadParams
from sitl_sim.sim import hover_state

P = QuadParams()


def test_table_one_hover_speed_and_default_limit():
    assert P.hover_rotor_speed_radps == pytest.approx(973.0, abs=0.5)
    assert P.omega_max_radps == pytest.approx(1376.0, abs=0.5)
    assert P.max_thrust_n == pytest.approx(2 * P.mass_kg * P.gravity_mps2)


def test_hover_equilibrium_has_zero_derivatives():
    state = hover_state(np.array([[1.0, 2.0, 10.0]]), yaw_rad=0.3)
    speeds = np.full((1, 4), P.hover_rotor_speed_radps)
    inputs, omega = mixer(speeds, P)
    assert inputs[0, 0] == pytest.approx(P.mass_kg * P.gravity_mps2)
    assert omega[0] == 0.0
    np.testing.assert_allclose(derivatives(state, inputs, omega, P), 0.0, atol=1e-12)


def test_hover_inputs_give_hover_rotor_speeds():
    wanted = np.array([[P.mass_kg * P.gravity_mps2, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(rotor_speeds(wanted, P), P.hover_rotor_speed_radps, rtol=1e-12)


def test_mixer_round_trip_inside_limits():
    rng = np.random.default_rng(1)
    speeds = rng.uniform(600.0, 1300.0, size=(50, 4))
    inputs, _ = mixer(speeds, P)
    np.testing.assert_allclose(rotor_speeds(inputs, P), speeds, rtol=1e-9)


def test_gyroscopic_speed_sign():
    _, omega = mixer(np.array([[1.0, 2.0, 3.0, 5.0]]), P)
    assert omega[0] == pytest.approx(2 + 5 - 1 - 3)


def test_saturated_inputs_stay_in_limits_and_keep_torque():
    wanted = np.array([[100.0, 0.05, 0.0, 0.0], [-5.0, 0.0, 0.0, 0.0], [9.81, 50.0, -50.0, 3.0]])
    speeds = rotor_speeds(wanted, P)
    assert np.all(speeds >= 0) and np.all(speeds <= P.omega_max_radps + 1e-9)
    # Full collective asked with a small roll torque: the torque survives the saturation.
    inputs, _ = mixer(speeds[:1], P)
    assert inputs[0, 1] == pytest.approx(0.05, rel=1e-6)


def test_fleet_step_equals_single_vehicle_steps():
    rng = np.random.default_rng(2)
    states = rng.normal(size=(6, 12)) * 0.3
    speeds = rng.uniform(800, 1200, size=(6, 4))
    fleet = rk4_step(states, speeds, 0.0025, P)
    for i in range(6):
        single = rk4_step(states[i:i + 1], speeds[i:i + 1], 0.0025, P)
        np.testing.assert_allclose(fleet[i], single[0], rtol=0, atol=1e-14)


def test_rk4_is_fourth_order():
    rng = np.random.default_rng(3)
    state0 = rng.normal(size=(1, 12)) * 0.5
    speeds = np.array([[900.0, 1100.0, 1000.0, 950.0]])

    def integrate(dt, duration=0.4):
        s = state0.copy()
        for _ in range(round(duration / dt)):
            s = rk4_step(s, speeds, dt, P)
        return s

    reference = integrate(0.4 / 1280)
    errors = [np.abs(integrate(dt) - reference).max() for dt in (0.4 / 20, 0.4 / 40, 0.4 / 80)]
    orders = [math.log2(errors[k] / errors[k + 1]) for k in range(2)]
    assert all(3.7 < order < 4.3 for order in orders), orders


@pytest.mark.parametrize("name,value", [
    ("mass_kg", 0.0), ("ixx_kgm2", -1e-3), ("izz_kgm2", float("nan")), ("thrust_factor_ns2", 0.0),
])
def test_bad_parameters_name_themselves(name, value):
    with pytest.raises(ValueError, match=name):
        QuadParams(**{name: value})


def test_rotor_limit_below_hover_is_refused():
    with pytest.raises(ValueError, match="omega_max_radps"):
        QuadParams(omega_max_radps=900.0)
