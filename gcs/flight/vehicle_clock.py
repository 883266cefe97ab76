"""One vehicle's own clock: the newest ``time_boot_ms`` it sent, and how fast it runs against wall time.

Waits that are about the vehicle (a climb, a mode change seen in HEARTBEAT) and the setpoint
stream are measured on this clock, so a simulated fleet at any speed-up behaves the same. Its
rate turns a vehicle-time timeout into wall time for what the link times in wall seconds
(command ACKs).
"""
from __future__ import annotations

import math

CLOCK_RATE_WINDOW_S = 1.0  # wall seconds over which the vehicle's clock rate is measured
MIN_WALL_TIMEOUT_S = 0.1  # a loopback round trip on a busy machine stays well within this


class VehicleClock:
    """The vehicle time of one autopilot, s, and its rate (vehicle seconds per wall second).

    Attributes:
        time_s: the newest vehicle time heard (None until the first time-stamped message).
        advanced_wall_s: wall time (``time.monotonic``) when ``time_s`` last advanced (inf before).
        rate: vehicle seconds per wall second, measured over :data:`CLOCK_RATE_WINDOW_S` (a
            sped-up SITL > 1); 1 until measured.
    """

    __slots__ = ("time_s", "advanced_wall_s", "rate", "_rate_anchor")

    def __init__(self) -> None:
        self.time_s: float | None = None
        self.advanced_wall_s = math.inf
        self.rate = 1.0
        self._rate_anchor: tuple[float, float] | None = None  # (wall, vehicle time) the rate counts from

    def advance(self, time_boot_ms: int, wall_s: float) -> float:
        """Take a message's ``time_boot_ms``, received at wall time ``wall_s``; returns it in seconds.

        The clock only moves forward: an older timestamp (a reordered packet) is returned but not kept.
        """
        t = time_boot_ms * 1e-3
        if self.time_s is None or t > self.time_s:
            self.time_s = t
            self.advanced_wall_s = wall_s
            anchor = self._rate_anchor
            if anchor is None:
                self._rate_anchor = (wall_s, t)
            elif wall_s - anchor[0] >= CLOCK_RATE_WINDOW_S:
                self.rate = (t - anchor[1]) / (wall_s - anchor[0])
                self._rate_anchor = (wall_s, t)
        return t

    def restart(self) -> None:
        """Forget the time heard so far (the vehicle rebooted); the next :meth:`advance` sets it again."""
        self.time_s = None
        self._rate_anchor = None

    def wall_timeout_s(self, vehicle_s: float) -> float:
        """Wall seconds in which ``vehicle_s`` of this vehicle's time pass (a sped-up SITL runs faster),
        at least :data:`MIN_WALL_TIMEOUT_S`."""
        return max(vehicle_s / max(self.rate, 1.0), MIN_WALL_TIMEOUT_S)
