"""The leader's closed-form dynamics (Table I), and the position loops' lag behind a moving setpoint."""
from __future__ import annotations

import pytest

from gcs.formation.potential import DEFAULT_FIELD
from gcs.offline.simulate import position_loop_gains
from gcs.paper.dynamics import leader_dynamics, regulator_lag


def test_leader_dynamics_of_table_1():
    dyn = leader_dynamics(DEFAULT_FIELD, 0.3606)
    assert dyn.closing_mps == pytest.approx(0.625)
    assert dyn.slow_time_constant_s == pytest.approx(78.7, abs=0.1)
    assert dyn.absolute_damping_lag_m == pytest.approx(28.85, abs=0.01)


def test_the_position_loops_lag_a_moving_setpoint_as_a_regulator_does():
    """λ3 = λ4 = 1 at the paper's 0.36 m/s: e = (λ3+λ4)v/(1+λ3λ4) = 0.36 m; a 20 Hz tick's held setpoint
    leads by v dt/2."""
    stiffness, damping = position_loop_gains()
    assert (stiffness, damping) == (2.0, 2.0)
    lag = regulator_lag(stiffness, damping, 0.3606, 0.05)
    assert lag.lag_m == pytest.approx(0.3606)
    assert lag.hold_lead_m == pytest.approx(0.009015)
    assert lag.expected_m(feed_forward=False) == pytest.approx(0.3606 - 0.009015)
    assert lag.expected_m(feed_forward=True) == pytest.approx(-0.009015)
    assert regulator_lag(10.0, 2.0, 0.3606, 0.05).lag_m == pytest.approx(0.07212)  # stiffer loops lag less
