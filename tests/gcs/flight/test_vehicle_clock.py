"""gcs.flight.vehicle_clock: a vehicle's time only moves forward, and its rate against wall time."""
from __future__ import annotations

import pytest

from gcs.flight.vehicle_clock import MIN_WALL_TIMEOUT_S, VehicleClock


def test_the_clock_only_moves_forward_and_remembers_when_it_did():
    clock = VehicleClock()
    assert clock.time_s is None
    assert clock.advance(2_000, wall_s=10.0) == 2.0
    assert clock.advance(1_500, wall_s=10.1) == 1.5  # a reordered packet: dated, not kept
    assert (clock.time_s, clock.advanced_wall_s) == (2.0, 10.0)


def test_the_rate_is_measured_over_a_wall_second_and_scales_timeouts():
    clock = VehicleClock()
    for k in range(31):  # 20x: 2 vehicle seconds every 0.1 wall second
        clock.advance(2_000 * k, wall_s=100.0 + 0.1 * k)
    assert clock.rate == pytest.approx(20.0)
    assert clock.wall_timeout_s(10.0) == pytest.approx(0.5)
    assert clock.wall_timeout_s(0.5) == MIN_WALL_TIMEOUT_S
