"""Clocks that run at different rates are told apart from lossy links (gcs.flight.clocks)."""
from __future__ import annotations

import math
import random

import pytest

from gcs.flight.clocks import CLOCK_STOP_SPREAD, CLOCK_WINDOW_S, ClockRates

PERIOD_S = 0.05


def fly(rates: list[float], seconds: float, *, loss: float = 0.0, jitter_s: float = 0.0, seed: int = 1):
    """Vehicle i stamps a report every 50 ms of its own clock, which runs at rates[i] from a boot
    100 s after the previous vehicle's; each report is lost with probability ``loss`` or delivered
    after 100 ms +- ``jitter_s``; each 20 Hz tick sees the newest report delivered by then. Returns
    the events and the judge."""
    rng = random.Random(seed)
    clocks = ClockRates([i + 1 for i in range(len(rates))], period_s=PERIOD_S)
    delivered = []  # per vehicle: (delivery time, stamp), in order of delivery
    for i, rate in enumerate(rates):
        reports = []
        for j in range(round(seconds * rate / PERIOD_S) + 1):
            sent_s = j * PERIOD_S / rate
            if j == 0 or rng.random() >= loss:
                reports.append((sent_s + 0.1 + rng.uniform(-jitter_s, jitter_s), 100.0 * i + j * PERIOD_S))
        delivered.append(sorted(reports))
    clock_s = [-math.inf] * len(rates)
    arrived_s = [0.0] * len(rates)
    cursor = [0] * len(rates)
    events = []
    for k in range(round(seconds / PERIOD_S) + 1):
        t = k * PERIOD_S
        for i, reports in enumerate(delivered):
            newest = clock_s[i]
            while cursor[i] < len(reports) and reports[cursor[i]][0] <= t:
                newest = max(newest, reports[cursor[i]][1])
                cursor[i] += 1
            if newest != clock_s[i]:
                clock_s[i], arrived_s[i] = newest, t
        event = clocks.note(t, clock_s, arrived_s)
        if event is not None:
            events.append(event)
    return events, clocks


def test_a_clock_at_another_rate_stops_the_run_naming_both_vehicles():
    events, _ = fly([1.0, 1.0, 0.8], CLOCK_WINDOW_S + 2.0)
    assert len(events) == 1
    event = events[0]
    assert event.stop and event.slow[0] == 3 and event.fast[0] in (1, 2)
    assert event.slow[1] == pytest.approx(0.8, abs=0.01) and event.spread == pytest.approx(0.25, abs=0.02)
    assert "system 3's clock ran at 0.80" in str(event) and "stopping" in str(event)
    assert event.as_dict()["event"] == "clock rates differ"


def test_a_lossy_jittery_link_is_not_a_slow_clock():
    events, clocks = fly([1.0, 1.0, 1.0], 60.0, loss=0.3, jitter_s=0.03)
    assert events == [] and clocks.worst_spread < 0.01


def test_a_small_difference_is_said_once_and_does_not_stop():
    events, clocks = fly([1.0, 1.05], 60.0)
    assert len(events) == 1 and not events[0].stop
    assert clocks.worst_spread == pytest.approx(0.05, abs=0.01) and clocks.worst_spread < CLOCK_STOP_SPREAD


def _judged(rows) -> tuple[list, ClockRates]:
    """Feed (t, clock_s, arrived_s) rows at 20 Hz; returns the events and the judge."""
    clocks = ClockRates([1, 2], period_s=PERIOD_S)
    events = [e for e in (clocks.note(t, c, a) for t, c, a in rows) if e is not None]
    return events, clocks


def test_a_backlog_read_unevenly_after_a_ground_station_stall_is_not_a_clock():
    """After the ground station stalled, vehicle 1's newest report reaches the next tick at once,
    vehicle 2's backlog only over 1.5 s: its ticks see fresh arrivals of reports up to 1.5 s old."""
    rows = []
    for k in range(round(80.0 / PERIOD_S)):
        t = k * PERIOD_S
        backlog_s = 1.5 - (t - 40.0) if 40.0 <= t < 41.5 else 0.0
        rows.append((t, [t, 100.0 + t - backlog_s], [t, t]))
    events, clocks = _judged(rows)
    assert events == [] and clocks.worst_spread < 0.01


def test_a_vehicle_silent_for_long_is_left_out_until_heard_again():
    """Silent from 3 s to 30 s: no third of a window holds enough of its reports to measure it by."""
    rows = []
    for k in range(round(80.0 / PERIOD_S)):
        t = k * PERIOD_S
        heard_s = 3.0 if 3.0 < t < 30.0 else t
        rows.append((t, [t, 100.0 + heard_s], [t, heard_s]))
    events, clocks = _judged(rows)
    assert events == [] and clocks.worst_spread < 1e-9
