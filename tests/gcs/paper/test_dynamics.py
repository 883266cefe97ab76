"""The leader's closed-form dynamics (Table I)."""
from __future__ import annotations

import pytest

from gcs.formation.potential import DEFAULT_FIELD
from gcs.paper.dynamics import leader_dynamics


def test_leader_dynamics_of_table_1():
    dyn = leader_dynamics(DEFAULT_FIELD, 0.3606)
    assert dyn.closing_mps == pytest.approx(0.625)
    assert dyn.slow_time_constant_s == pytest.approx(78.7, abs=0.1)
    assert dyn.absolute_damping_lag_m == pytest.approx(28.85, abs=0.01)
