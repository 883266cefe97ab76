"""Clocks that run at different rates are told apart from lossy links (gcs.flight.clocks)."""
from __future__ import annotations

import math
import random

import pytest

from gcs.flight.clocks import CLOCK_STOP_SPREAD, CLOCK_WINDOW_S, ClockRates

PERIOD_S = 0.05


def fly(rates: list[float], seconds: float, *, loss: float = 0.0, seed: int = 1):
    """Vehicles reporting at 20 Hz of the formation clock, vehicle i's stamps running at rates[i]
    from boots 100 s apart, each report lost with probability ``loss``; returns the events."""
    rng = random.Random(seed)
    clocks = ClockRates([i + 1 for i in range(len(rates))], period_s=PERIOD_S)
    clock_s = [-math.inf] * len(rates)
    arrived_s = [0.0] * len(rates)
    events = []
    for k in range(round(seconds / PERIOD_S) + 1):
        t = k * PERIOD_S
        for i, rate in enumerate(rates):
            if k == 0 or rng.random() >= loss:
                clock_s[i] = 100.0 * i + rate * t
                arrived_s[i] = t
        event = clocks.note(t, clock_s, arrived_s)
        if event is not None:
            events.append(event)
    return events, clocks


def test_a_clock_at_another_rate_stops_the_run_naming_both_vehicles():
    events, _ = fly([1.0, 1.0, 0.8], CLOCK_WINDOW_S + 0.05)
    assert len(events) == 1
    event = events[0]
    assert event.stop and event.slow[0] == 3 and event.fast[0] in (1, 2)
    assert event.slow[1] == pytest.approx(0.8, abs=0.01) and event.spread == pytest.approx(0.25, abs=0.02)
    assert "system 3's clock ran at 0.80" in str(event) and "stopping" in str(event)
    assert event.as_dict()["event"] == "clock rates differ"


def test_a_lossy_link_is_not_a_slow_clock():
    events, clocks = fly([1.0, 1.0, 1.0], 60.0, loss=0.3)
    assert events == [] and clocks.worst_spread < 0.02


def test_a_small_difference_is_said_once_and_does_not_stop():
    events, clocks = fly([1.0, 1.05], 60.0)
    assert len(events) == 1 and not events[0].stop
    assert clocks.worst_spread == pytest.approx(0.05, abs=0.01) and clocks.worst_spread < CLOCK_STOP_SPREAD


def test_a_vehicle_heard_over_less_than_half_the_window_is_left_out():
    clocks = ClockRates([1, 2], period_s=PERIOD_S)
    for k in range(round(2 * CLOCK_WINDOW_S / PERIOD_S)):
        t = k * PERIOD_S
        # Vehicle 2 went silent at 3 s: its latest report, and its clock, stay where they were.
        assert clocks.note(t, [t, min(t, 3.0) * 0.5], [t, min(t, 3.0)]) is None
