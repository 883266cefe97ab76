"""Whether the vehicles' clocks run at one rate: a formation needs one time.

Real vehicles keep time within parts per million of each other, but separate simulations do
not: two ``sitl-fleet`` processes at different speed-ups, or PX4 SIH instances asked for
``--speed 5`` on a machine that cannot give it (each then runs at whatever rate it gets).
Every vehicle then flies the same setpoints on its own time base, so a vehicle whose clock runs
at 0.8x the others' flies its velocities 20 % slower than the law assumes: the formation breaks
(three PX4 SIH at ``--speed 5`` here came to 6.25 m of each other, under the 10 m safety
distance). No setpoint can make up for it, so the run must not fly on.

:class:`ClockRates` measures, at every tick, each vehicle's clock rate over the last
:data:`CLOCK_WINDOW_S` of formation time: how far the time stamp of its latest position report
advanced, per second of formation time between the ticks that first saw those two reports
(:meth:`gcs.flight.health.FleetHealth.position_arrival_s`). Measured between arrivals, a report
lost or late shortens both, so a lossy link does not look like a slow clock. It judges the
spread, the fastest rate over the slowest: beyond :data:`CLOCK_WARN_SPREAD` it says so once,
beyond :data:`CLOCK_STOP_SPREAD` it tells the run to stop (once). A vehicle heard over less than half
the window is left out. The judgement reads only what the ticks saw, so a replayed log gives
the same events. No I/O.
"""
from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from dataclasses import dataclass

from gcs.flight.vehicle import VehicleError

CLOCK_WINDOW_S = 10.0  # formation time over which the clocks' advances are compared
# One report period (50 ms at 20 Hz) of timing error over 10 s is 0.5 %: well under these.
CLOCK_WARN_SPREAD = 0.02
CLOCK_STOP_SPREAD = 0.10


class ClockMismatch(VehicleError):
    """The vehicles' clocks ran too far apart for a formation; the message says whose and by how much."""


@dataclass(frozen=True)
class ClockEvent:
    """The vehicles' clocks ran at different rates over the window ending at formation time ``t_s``.

    ``slow``/``fast``: (system id, vehicle seconds per second of formation time) of the slowest and
    the fastest clock; ``window_s``: formation time of the window; ``stop``: beyond :data:`CLOCK_STOP_SPREAD`.
    """

    t_s: float
    slow: tuple[int | None, float]
    fast: tuple[int | None, float]
    window_s: float
    stop: bool

    @property
    def spread(self) -> float:
        """How much faster the fastest clock ran than the slowest (0.25: 25 %)."""
        return self.fast[1] / self.slow[1] - 1.0

    def as_dict(self) -> dict[str, float | int | str | None]:
        return {"t_s": self.t_s, "event": "clock rates differ", "slow_system_id": self.slow[0],
                "slow_rate": self.slow[1], "fast_system_id": self.fast[0], "fast_rate": self.fast[1],
                "stop": self.stop}

    def __str__(self) -> str:
        (slow_id, slow_rate), (fast_id, fast_rate) = self.slow, self.fast
        text = (f"t={self.t_s:.1f} s: the vehicles' clocks run at different rates: over the last {self.window_s:g} s "
                f"of formation time system {slow_id}'s clock ran at {slow_rate:.3f} s per second and system "
                f"{fast_id}'s at {fast_rate:.3f} ({self.spread:.0%} faster)")
        if self.stop:
            return (text + "; the vehicles do not share one time, so no formation can hold between them: stopping. "
                    "Run every simulation at the same speed-up, one this machine sustains (or lock-step)")
        return text + "; the formation drifts apart if the gap grows"


class ClockRates:
    """Judges the spread of the vehicles' clock rates, tick by tick (see the module docstring).

    Args:
        system_ids: the vehicles', in fleet order (names in the messages).
        period_s: the formation period, s.
    """

    def __init__(self, system_ids: Sequence[int | None], *, period_s: float) -> None:
        self.system_ids = list(system_ids)
        self.window_ticks = max(1, round(CLOCK_WINDOW_S / period_s))
        self.window_s = self.window_ticks * period_s
        self._history: collections.deque[tuple[Sequence[float], Sequence[float]]] = collections.deque(
            maxlen=self.window_ticks + 1)
        self.warned = False
        self.stopped = False
        self.worst_spread = 0.0

    def note(self, t_s: float, clock_s: Sequence[float], arrived_s: Sequence[float]) -> ClockEvent | None:
        """Tick at formation time ``t_s``: each vehicle's latest position time on its own clock
        (``clock_s``, s; -inf before any) and the formation time its tick first saw it (``arrived_s``).
        Returns an event to say, or None."""
        history = self._history
        history.append((list(clock_s), list(arrived_s)))
        if len(history) <= self.window_ticks:
            return None
        (old_clock, old_arrived), (new_clock, new_arrived) = history[0], history[-1]
        rates = []
        for sysid, c0, a0, c1, a1 in zip(self.system_ids, old_clock, old_arrived, new_clock, new_arrived):
            if math.isfinite(c0) and a1 - a0 >= self.window_s / 2:
                rates.append((sysid, (c1 - c0) / (a1 - a0)))
        if len(rates) < 2:
            return None
        slow = min(rates, key=lambda entry: entry[1])
        fast = max(rates, key=lambda entry: entry[1])
        if slow[1] <= 0.0:
            return None
        spread = fast[1] / slow[1] - 1.0
        self.worst_spread = max(self.worst_spread, spread)
        stop = spread > CLOCK_STOP_SPREAD
        if (stop and not self.stopped) or (spread > CLOCK_WARN_SPREAD and not self.warned):
            self.warned = True
            self.stopped = stop
            return ClockEvent(t_s, slow, fast, self.window_s, stop)
        return None
