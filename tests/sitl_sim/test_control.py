"""Backstepping loops of eq. (36)-(43) flying the model: settling, tilt limit, saturation."""
import math

import numpy as np
import pytest

from sitl_sim.control import ARDUCOPTER_SHAPING, SHAPED_SIZE, BacksteppingGains, Reference, SetpointShaping, shape_one
from sitl_sim.sim import QuadrotorFleet, hover_state

TILT_LIMIT_DEG = 35.0


def fly(fleet: QuadrotorFleet, seconds: float, sample_s: float = 0.05):
    samples = []
    for _ in range(round(seconds / sample_s)):
        fleet.advance(sample_s)
        samples.append((fleet.pos_m.copy(), fleet.tilt_rad.copy()))
    pos = np.array([s[0] for s in samples])
    tilt = np.array([s[1] for s in samples])
    return pos, tilt


def test_case_one_step_settles_with_bounded_overshoot_and_tilt():
    """From rest at (0,0,0) to the paper's Case 1 point (30,20,10)."""
    fleet = QuadrotorFleet(hover_state(np.zeros((1, 3))))
    target = np.array([30.0, 20.0, 10.0])
    fleet.reference = Reference(pos_m=[target])
    pos, tilt = fly(fleet, 30.0)
    assert np.linalg.norm(pos[-1, 0] - target) < 0.5
    outside = np.flatnonzero(np.linalg.norm(pos[:, 0] - target, axis=1) >= 0.5)
    settling_time_s = (outside[-1] + 1) * 0.05
    assert settling_time_s < 15.0
    overshoot = np.max((pos[:, 0] - target) @ (target / np.linalg.norm(target)))
    assert overshoot < 0.2 * np.linalg.norm(target)
    assert pos[:, 0, 2].max() < 10.5
    assert math.degrees(tilt.max()) <= TILT_LIMIT_DEG + 1e-6


def test_hover_holds_still():
    fleet = QuadrotorFleet(hover_state(np.array([[5.0, -3.0, 10.0]])))
    pos, tilt = fly(fleet, 5.0)
    np.testing.assert_allclose(pos[-1, 0], [5.0, -3.0, 10.0], atol=1e-9)
    assert tilt.max() < 1e-9


def test_far_setpoint_stays_finite_and_in_limits():
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]])))
    fleet.reference = Reference(pos_m=[[1000.0, 0.0, 10.0], [-700.0, 700.0, 1000.0]])
    for _ in range(400):
        fleet.advance(0.05)
        assert np.all(np.isfinite(fleet.state))
        assert np.all(fleet.rotor_speeds_radps <= fleet.params.omega_max_radps + 1e-9)
        assert np.all(fleet.rotor_speeds_radps >= 0.0)
        assert math.degrees(fleet.tilt_rad.max()) <= TILT_LIMIT_DEG + 1e-6


def test_velocity_feed_forward_follows_moving_reference_without_lag():
    """Extension beyond the paper: (pos, vel, acc) setpoints are tracked without lag."""
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 10.0]])))
    velocity = np.array([0.3, -0.2, 0.0])
    for k in range(1, 1201):
        t = k * 0.05
        fleet.reference = Reference(pos_m=[velocity * t + [0, 0, 10]], vel_mps=[velocity])
        fleet.advance(0.05)
    assert np.linalg.norm(fleet.pos_m[0] - (velocity * 60.0 + [0, 0, 10])) < 0.01


def test_position_only_setpoint_lags_as_the_paper_regulator():
    """Without feed-forward, eq. (37) lags a ramp by (λ3+λ4)v/(1+λ3λ4) = v."""
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 10.0]])))
    velocity = np.array([0.3, 0.0, 0.0])
    for k in range(1, 1201):
        fleet.reference = Reference(pos_m=[velocity * k * 0.05 + [0, 0, 10]])
        fleet.advance(0.05)
    lag = velocity[0] * 60.0 - fleet.pos_m[0, 0]
    assert lag == pytest.approx(0.3, abs=0.01)


def test_velocity_only_axes_track_velocity():
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 10.0]])))
    fleet.reference = Reference(pos_m=[[0.0, 0.0, 10.0]], vel_mps=[[2.0, 0.0, 0.0]],
                                track_pos=[[False, True, True]])
    fly(fleet, 10.0)
    assert fleet.vel_mps[0, 0] == pytest.approx(2.0, abs=1e-3)
    assert abs(fleet.pos_m[0, 1]) < 1e-6


def test_yaw_setpoint_and_yaw_rate():
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]])))
    fleet.reference = Reference(pos_m=[[0, 0, 10], [0, 0, 10]], yaw_rad=[math.radians(170), 0.0],
                                yaw_rate_radps=[0.0, 0.5], track_yaw=[True, False])
    fly(fleet, 6.0)
    assert fleet.euler_rad[0, 2] == pytest.approx(math.radians(170), abs=1e-3)
    assert fleet.state[1, 11] == pytest.approx(0.5, abs=1e-3)


def test_disarmed_vehicle_falls_and_rests_on_the_ground():
    fleet = QuadrotorFleet(hover_state(np.array([[3.0, 4.0, 2.0]])))
    fleet.motors_on[:] = False
    fly(fleet, 2.0)
    np.testing.assert_allclose(fleet.pos_m[0], [3.0, 4.0, 0.0], atol=1e-12)
    assert fleet.on_ground[0] and np.all(fleet.vel_mps == 0.0)


def test_takeoff_from_the_ground():
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 0.0]])))
    fleet.reference = Reference(pos_m=[[0.0, 0.0, 10.0]])
    fly(fleet, 8.0)
    assert fleet.pos_m[0, 2] == pytest.approx(10.0, abs=0.05)


@pytest.mark.parametrize("kwargs,name", [
    ({"lambdas": (1.0,) * 11}, "lambdas"),
    ({"lambdas": (1.0,) * 11 + (-1.0,)}, "λ12"),
    ({"tilt_limit_rad": 0.0}, "tilt_limit_rad"),
])
def test_bad_gains_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=name):
        BacksteppingGains(**kwargs)


def test_physics_rate_too_low_for_attitude_loop_is_refused():
    with pytest.raises(ValueError, match="physics_hz"):
        QuadrotorFleet(hover_state(np.zeros((1, 3))), physics_hz=50.0)


def _accelerating_reference(fleet: QuadrotorFleet, t_s: float, acc_mps2: float, until_s: float) -> None:
    """Vehicle 0 asked to accelerate east at ``acc_mps2`` from t = 0 to ``until_s``, then to cruise."""
    t = min(t_s, until_s)
    cruise = acc_mps2 * until_s
    fleet.reference.pos_m[0] = [0.5 * acc_mps2 * t * t + cruise * (t_s - t), 0.0, 10.0]
    fleet.reference.vel_mps[0] = [acc_mps2 * t, 0.0, 0.0]
    fleet.reference.acc_mps2[0] = [acc_mps2 if t_s < until_s else 0.0, 0.0, 0.0]


def _along_track_error_m(shaping: SetpointShaping | None) -> np.ndarray:
    fleet = QuadrotorFleet(hover_state(np.array([[0.0, 0.0, 10.0]])), shaping=shaping)
    errors = []
    for k in range(400):  # 10 s, setpoints at 40 Hz
        _accelerating_reference(fleet, k / 40, 2.0, 2.0)
        fleet.advance(1 / 40)
        _accelerating_reference(fleet, (k + 1) / 40, 2.0, 2.0)
        errors.append(fleet.reference.pos_m[0, 0] - fleet.pos_m[0, 0])
    return np.array(errors)


def test_arducopter_shaping_lets_an_acceleration_step_in_at_the_jerk_limit_then_catches_up():
    plain, shaped = _along_track_error_m(None), _along_track_error_m(ARDUCOPTER_SHAPING)
    # The feed-forward step of 2 m/s² takes 2 / 5 = 0.4 s to build up at PSC_JERK_XY = 5 m/s³: the shaped
    # vehicle falls behind by more than the paper's one does, then closes the gap.
    assert shaped.max() > plain.max() + 0.1
    assert abs(shaped[-1]) < 0.1 and abs(plain[-1]) < 0.1


def test_the_shaped_acceleration_changes_at_most_at_the_jerk_limit():
    d = np.zeros(SHAPED_SIZE)
    limits = ARDUCOPTER_SHAPING.pack()
    dt = 1 / 400
    accels = []
    for k in range(2000):  # 5 s
        t = (k + 1) * dt
        shape_one(d, np.array([t * t, 0.0, 0.0]), np.array([2 * t, 0.0, 0.0]), np.array([2.0, 0.0, 0.0]),
                  np.ones(3, bool), limits, dt)
        accels.append(d[4])
    jerk = np.diff(accels) / dt
    assert jerk.max() <= ARDUCOPTER_SHAPING.jerk_max_mpss + 1e-9
    assert accels[39] == pytest.approx(ARDUCOPTER_SHAPING.jerk_max_mpss * 40 * dt)  # 0.1 s at 5 m/s³
    assert accels[-1] == pytest.approx(2.0, abs=0.01)  # then it follows the feed-forward
    assert d[0] == pytest.approx(25.0, abs=0.05)  # and the commanded position (t² at 5 s)


def test_shaping_limits_must_be_positive():
    with pytest.raises(ValueError, match="jerk_max_mpss"):
        SetpointShaping(accel_max_mps2=2.5, jerk_max_mpss=0.0)


def test_the_sitl_fleet_option_gives_the_shaping_and_refuses_bad_limits(capsys):
    from sitl_sim.cli import build_parser

    assert build_parser().parse_args([]).setpoint_shaping is None
    assert build_parser().parse_args(["--setpoint-shaping", "2.5,5"]).setpoint_shaping == ARDUCOPTER_SHAPING
    for bad in ("2.5", "2.5,-5"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["--setpoint-shaping", bad])
        assert "expected ACCEL,JERK" in capsys.readouterr().err
