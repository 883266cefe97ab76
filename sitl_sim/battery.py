"""The battery model: a 4S LiPo of 5 Ah drawing 15 A at hover thrust and 0.5 A idle, its
voltage linear in the charge left.

The fleet integrates every vehicle's current (:func:`battery_current_a`) into the charge
drawn once per tick for the whole fleet; a :class:`Battery` reads one vehicle's share and
turns it into what SYS_STATUS and BATTERY_STATUS report.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

BATTERY_CAPACITY_MAH = 5000.0
BATTERY_HOVER_CURRENT_A = 15.0
BATTERY_IDLE_CURRENT_A = 0.5
CELL_FULL_V, CELL_EMPTY_V, CELLS = 4.2, 3.5, 4
HOVER_THRUST_N = 9.81 * 1.0  # the model's weight (1 kg): thrust at which the hover current flows


def battery_current_a(thrust_n: np.ndarray | float, armed: np.ndarray | bool) -> np.ndarray:
    """Battery current, A: the idle current plus a share of the hover current proportional to the
    rotor thrust (N) while armed, none disarmed; one vehicle's floats or a fleet's (N,) arrays."""
    return np.where(armed, BATTERY_IDLE_CURRENT_A + BATTERY_HOVER_CURRENT_A * np.asarray(thrust_n) / HOVER_THRUST_N,
                    0.0)


class Battery:
    """One vehicle's battery, as its telemetry reports it.

    Args:
        read_consumed_mah: the charge the fleet has drawn from it so far, mAh (None: a full battery).
    """

    def __init__(self, read_consumed_mah: Callable[[], float] | None = None) -> None:
        self.read_consumed_mah = read_consumed_mah

    @property
    def consumed_mah(self) -> float:
        """Charge drawn so far, mAh."""
        return 0.0 if self.read_consumed_mah is None else self.read_consumed_mah()

    @staticmethod
    def current_a(thrust_n: float, armed: bool) -> float:
        """The current flowing now, A (:func:`battery_current_a` of one vehicle)."""
        return float(battery_current_a(thrust_n, armed))

    def voltage_and_remaining(self) -> tuple[float, int]:
        """(pack voltage in V, charge left in whole percent)."""
        remaining = max(0.0, 1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH)
        volts = CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * remaining)
        return volts, int(round(remaining * 100))
