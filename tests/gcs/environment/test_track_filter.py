import numpy as np
import pytest

from gcs.environment.track_filter import AlphaBetaFilter, FilterGains


def _run(times, positions, velocities=None):
    f = AlphaBetaFilter(times[0], positions[0], None if velocities is None else velocities[0])
    for k in range(1, len(times)):
        f.update(times[k], positions[k], None if velocities is None else velocities[k])
    return f


def test_constant_velocity_is_tracked_without_lag_from_positions_alone():
    t = np.arange(0, 10, 0.2)
    pos = np.stack([3.0 * t, -1.0 * t, np.full_like(t, 10.0)], axis=1)
    f = _run(t, pos)
    np.testing.assert_allclose(f.vel_mps, [3.0, -1.0, 0.0], atol=1e-9)
    p, v = f.predict(t[-1] + 0.5)
    np.testing.assert_allclose(p, [3.0 * (t[-1] + 0.5), -(t[-1] + 0.5), 10.0], atol=1e-9)


def test_irregular_sample_times_and_a_message_velocity():
    t = np.array([0.0, 0.13, 0.41, 0.45, 1.2, 2.0])
    pos = np.stack([2.0 * t, 0 * t, 0 * t], axis=1)
    vel = np.tile([2.0, 0.0, 0.0], (len(t), 1))
    f = _run(t, pos, vel)
    np.testing.assert_allclose(f.pos_m, pos[-1], atol=1e-9)
    np.testing.assert_allclose(f.vel_mps, [2.0, 0.0, 0.0])


def test_after_a_turn_the_error_decays_within_a_few_seconds():
    # 5 m/s east, then north from t = 10 s; reports at 5 Hz with positions only.
    t = np.arange(0, 20, 0.2)
    pos = np.where((t < 10)[:, None], np.stack([5 * t, 0 * t, 0 * t], 1),
                   np.stack([np.full_like(t, 50.0), 5 * (t - 10), 0 * t], 1))
    f = AlphaBetaFilter(t[0], pos[0])
    errors = []
    for k in range(1, len(t)):
        f.update(t[k], pos[k])
        errors.append(float(np.linalg.norm(f.pos_m - pos[k])))
    errors = np.array(errors)
    after = t[1:] >= 10
    assert errors[after].max() < 2.0
    assert errors[t[1:] >= 14].max() < 0.1


def test_out_of_order_samples_and_unstable_gains_are_refused():
    f = AlphaBetaFilter(1.0, np.zeros(3))
    with pytest.raises(ValueError, match="time order"):
        f.update(1.0, np.ones(3))
    with pytest.raises(ValueError, match="stable"):
        FilterGains(alpha=1.0, beta=2.5)


def test_the_measured_lag_shrinks_with_the_rate_and_vanishes_with_reported_velocity():
    from tools.track_filter_lag import lag
    slow, fast = lag(2.0, "turn", with_velocity=False), lag(5.0, "turn", with_velocity=False)
    assert fast[0] < slow[0] and fast[1] < slow[1]
    assert 0.5 < fast[0] < 1.5 and fast[1] < 2.0
    assert lag(5.0, "stop", with_velocity=True) == (0.0, 0.0)
