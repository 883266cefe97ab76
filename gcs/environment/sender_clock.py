"""A sender's clock on the formation's: the offset between the time a sender stamps on its
reports and the time they arrive, as :mod:`gcs.flight.vehicle_clock` keeps a vehicle's clock.

A report stamped s (FOLLOW_TARGET.timestamp, GLOBAL_POSITION_INT.time_boot_ms) that arrives at
formation time a was sampled at s + offset, with offset = a − s − latency. The latency of one
packet is unknown, but its least value over a window is the link's floor: the estimate is
min(a − s) over the last :data:`OFFSET_WINDOW_S` of arrivals, the packet that waited least,
less ``latency_s`` (the link's one-way floor, if known; 0 on loopback). A report that waited
longer than that in a queue or behind a lost packet is then placed at its true sample time,
and the track filter extrapolates it to the tick (:mod:`gcs.environment.track_filter`).

A sender whose stamps jump back (it rebooted) or run away from the arrivals by more than
:data:`CLOCK_JUMP_S` starts a new estimate. Its clock must run at the formation's rate, as
the vehicles' must (:mod:`gcs.flight.clocks`): a sender on wall time beside a sped-up fleet
is off by the window's drift.
"""
from __future__ import annotations

import collections
import math

OFFSET_WINDOW_S = 5.0  # of arrival time: long enough to hold a packet that waited least, short enough for drift
CLOCK_JUMP_S = 2.0  # a stamp this far from the estimate is a new clock, not a late packet


class SenderClock:
    """The offset of one sender's clock from the formation's, s.

    Args:
        latency_s: the link's one-way latency floor, s (subtracted from every estimate).
    """

    __slots__ = ("latency_s", "_window")

    def __init__(self, *, latency_s: float = 0.0) -> None:
        if not (math.isfinite(latency_s) and latency_s >= 0.0):
            raise ValueError(f"latency_s must be a non-negative number of seconds, got {latency_s!r}")
        self.latency_s = latency_s
        self._window: collections.deque[tuple[float, float]] = collections.deque()  # (arrival, arrival - stamp)

    def sample_time_s(self, stamp_s: float, arrival_s: float) -> float:
        """The formation time at which the report stamped ``stamp_s`` (sender clock), arriving at
        ``arrival_s`` (formation clock), was sampled; never later than its arrival."""
        delay = arrival_s - stamp_s
        window = self._window
        if window and abs(delay - min(d for _, d in window)) > CLOCK_JUMP_S:
            window.clear()
        while window and window[0][0] < arrival_s - OFFSET_WINDOW_S:
            window.popleft()
        window.append((arrival_s, delay))
        offset = min(d for _, d in window) - self.latency_s
        return min(stamp_s + offset, arrival_s)
