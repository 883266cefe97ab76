"""The battery model: current from thrust and arming, voltage and charge from the charge drawn."""
from __future__ import annotations

import numpy as np
import pytest

from sitl_sim.battery import (BATTERY_CAPACITY_MAH, BATTERY_HOVER_CURRENT_A, BATTERY_IDLE_CURRENT_A, CELL_EMPTY_V,
                              CELL_FULL_V, CELLS, HOVER_THRUST_N, Battery, battery_current_a)


def test_current_is_idle_plus_a_share_of_hover_while_armed_and_none_disarmed():
    assert Battery.current_a(HOVER_THRUST_N, True) == pytest.approx(BATTERY_IDLE_CURRENT_A + BATTERY_HOVER_CURRENT_A)
    assert Battery.current_a(HOVER_THRUST_N, False) == 0.0
    np.testing.assert_allclose(battery_current_a(np.array([0.0, HOVER_THRUST_N]), np.array([True, False])),
                               [BATTERY_IDLE_CURRENT_A, 0.0])


def test_voltage_and_charge_fall_linearly_with_the_charge_drawn():
    assert Battery().voltage_and_remaining() == (pytest.approx(CELLS * CELL_FULL_V), 100)
    drawn = [BATTERY_CAPACITY_MAH / 2]
    volts, remaining = Battery(lambda: drawn[0]).voltage_and_remaining()
    assert volts == pytest.approx(CELLS * (CELL_EMPTY_V + CELL_FULL_V) / 2) and remaining == 50
    drawn[0] = 2 * BATTERY_CAPACITY_MAH
    assert Battery(lambda: drawn[0]).voltage_and_remaining() == (pytest.approx(CELLS * CELL_EMPTY_V), 0)
