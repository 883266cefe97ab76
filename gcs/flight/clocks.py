"""Whether the vehicles' clocks run at one rate: a formation needs one time.

Real vehicles keep time within parts per million of each other, but separate simulations do
not: two ``sitl-fleet`` processes at different speed-ups, or PX4 SIH instances asked for
``--speed 5`` on a machine that cannot give it (each then runs at whatever rate it gets).
Every vehicle then flies the same setpoints on its own time base, so a vehicle whose clock runs
at 0.8x the others' flies its velocities 20 % slower than the law assumes: the formation breaks
(three PX4 SIH at ``--speed 5`` here came to 6.25 m of each other, under the 10 m safety
distance). No setpoint can make up for it, so the run must not fly on.

:class:`ClockRates` measures, once a second, each vehicle's clock rate over the last
:data:`CLOCK_WINDOW_S` of formation time, from how its offset from the formation clock drifts:
at every tick where its latest position report is fresh (seen within :data:`FRESH_WITHIN_S`),
the report's time stamp minus the tick's formation time; the median of those offsets over the
window's last third, minus their median over its first third, per second between the two. A
clock at another rate drifts without bound; a lost report, jitter, or the ground station
stalling for a few seconds (after which each link's backlog is read at its own pace, so the
vehicles' reports reach the ticks unevenly) only moves some offsets for a while, which the
medians leave out. It judges the spread, the fastest rate over the slowest: beyond
:data:`CLOCK_WARN_SPREAD` it says so once, beyond :data:`CLOCK_STOP_SPREAD` it tells the run to
stop (once). A vehicle fresh at fewer than half the ticks of either third is left out. The
judgement reads only what the ticks saw, so a replayed log gives the same events. No I/O.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.flight.vehicle import VehicleError

CLOCK_WINDOW_S = 30.0  # formation time over which the clocks' drifts are measured
CLOCK_JUDGE_EVERY_S = 1.0  # formation time between two judgements
# One sitl-fleet (one clock) under 20 % loss, 100 +- 30 ms of latency and a ground station that
# stalls for seconds at a time stays far under these.
CLOCK_WARN_SPREAD = 0.03
CLOCK_STOP_SPREAD = 0.10
FRESH_WITHIN_S = 0.25  # a tick counts a vehicle's offset only if it saw its report this recently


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
        self.window_ticks = max(2, round(CLOCK_WINDOW_S / period_s))
        self.window_s = self.window_ticks * period_s
        self.judge_every_ticks = max(1, round(CLOCK_JUDGE_EVERY_S / period_s))
        n = len(self.system_ids)
        self._times = np.zeros(self.window_ticks + 1)
        self._clock = np.full((self.window_ticks + 1, n), -np.inf)
        self._arrived = np.zeros((self.window_ticks + 1, n))
        self._ticks = 0
        self.warned = False
        self.stopped = False
        self.worst_spread = 0.0

    def note(self, t_s: float, clock_s: Sequence[float], arrived_s: Sequence[float]) -> ClockEvent | None:
        """Tick at formation time ``t_s``: each vehicle's latest position time on its own clock
        (``clock_s``, s; -inf before any) and the formation time its tick first saw it (``arrived_s``).
        Returns an event to say, or None."""
        row = self._ticks % (self.window_ticks + 1)
        self._times[row] = t_s
        self._clock[row] = clock_s
        self._arrived[row] = arrived_s
        self._ticks += 1
        if self._ticks <= self.window_ticks or self._ticks % self.judge_every_ticks:
            return None
        rates = self._rates(oldest=self._ticks % (self.window_ticks + 1))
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

    def _rates(self, *, oldest: int) -> list[tuple[int | None, float]]:
        """(system id, measured clock rate) of each vehicle fresh often enough in both thirds of the window."""
        order = (np.arange(self.window_ticks + 1) + oldest) % (self.window_ticks + 1)
        times = self._times[order]
        clock, arrived = self._clock[order], self._arrived[order]
        offset = np.where((times[:, None] - arrived <= FRESH_WITHIN_S) & np.isfinite(clock),
                          clock - times[:, None], np.nan)
        third = len(times) // 3
        early, late = offset[:third], offset[-third:]
        counted = ((np.isfinite(early).sum(axis=0) >= third / 2) & (np.isfinite(late).sum(axis=0) >= third / 2))
        if not counted.any():
            return []
        span_s = float(np.median(times[-third:]) - np.median(times[:third]))
        drift = (np.nanmedian(late[:, counted], axis=0) - np.nanmedian(early[:, counted], axis=0)) / span_s
        ids = [sysid for sysid, ok in zip(self.system_ids, counted) if ok]
        return [(sysid, 1.0 + float(d)) for sysid, d in zip(ids, drift)]
