"""gcs.record.setpoint_lag: a vehicle's lag behind its setpoints, along their motion."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.record.setpoint_lag import setpoint_lag

TICK_S = 0.05


def _ramp(ticks: int, speed_mps: float, direction=(0.6, 0.8, 0.0)) -> np.ndarray:
    return np.outer(np.arange(ticks) * TICK_S * speed_mps, direction)


def test_a_vehicle_behind_its_moving_setpoints_lags_by_that_distance_along_their_motion():
    sp = _ramp(200, 0.4)
    behind = sp - 0.3 * np.array([0.6, 0.8, 0.0]) + np.array([0.0, 0.0, 0.2])  # 0.2 m off the track: not lag
    lag = setpoint_lag(sp, behind, tick_s=TICK_S, window_s=5.0)
    assert lag.lag_m == pytest.approx(0.3)
    assert lag.speed_mps == pytest.approx(0.4)
    assert lag.ticks == 100


def test_ahead_is_negative_and_setpoints_at_rest_have_no_lag():
    sp = _ramp(50, 0.4)
    assert setpoint_lag(sp, sp + 0.1 * np.array([0.6, 0.8, 0.0]), tick_s=TICK_S, window_s=10.0).lag_m == \
        pytest.approx(-0.1)
    still = np.tile([1.0, 2.0, 3.0], (50, 1))
    at_rest = setpoint_lag(still, still + 1.0, tick_s=TICK_S, window_s=10.0)
    assert (at_rest.lag_m, at_rest.speed_mps) == (0.0, 0.0)


def test_the_window_is_the_end_of_the_run():
    sp = _ramp(400, 0.4)
    pos = sp.copy()
    pos[:200] -= 0.5 * np.array([0.6, 0.8, 0.0])  # behind only in the first half
    assert setpoint_lag(sp, pos, tick_s=TICK_S, window_s=5.0).lag_m == pytest.approx(0.0)
    assert setpoint_lag(sp, pos, tick_s=TICK_S, window_s=100.0).lag_m == pytest.approx(0.5 * 199 / 399)


def test_too_few_setpoints_or_mismatched_arrays():
    assert setpoint_lag(np.zeros((1, 3)), np.zeros((1, 3)), tick_s=TICK_S, window_s=1.0) is None
    with pytest.raises(ValueError, match="must match"):
        setpoint_lag(np.zeros((3, 3)), np.zeros((2, 3)), tick_s=TICK_S, window_s=1.0)
