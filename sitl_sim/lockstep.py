"""Lock-step pacing (``sitl-fleet --lockstep``): sim time as fast as the CPU allows, never
further ahead of the ground station than its setpoints allow.

Paced to wall time, a fleet at a high speed-up outruns a ground station that falls behind for
a moment, and the vehicles' offboard-loss failsafes trip on a GCS that is merely slow. In
lock-step, as with PX4 SITL in lock-step with Gazebo, the fleet instead waits for the ground
station before each tick that would take a vehicle too far past the setpoints it was sent:

* A vehicle's *setpoint time* is the sim time of the position report (LOCAL_POSITION_NED or
  GLOBAL_POSITION_INT) its newest SET_POSITION_TARGET_* answers: the last report the vehicle
  sent, if it went out in the last tick, else the sim time at which the setpoint arrived. The
  fleet handles packets only between ticks, after each tick has sent its telemetry, so a
  setpoint that arrives then was sent by a ground station that had the chance to read that
  report.
* The tick that starts at sim time ``now`` runs only when every *gated* vehicle's setpoint
  time is at least ``now - lead_s``. With the default lead of one 40 Hz tick (25 ms), a ground
  station that answers every 20 Hz report holds the fleet right after each report: its
  answers to the reports of time T act from the tick at T, as on a paced fleet whose ground
  station answers within a tick, whatever either process's speed, and the two processes take
  turns. (Counting a setpoint from its arrival instead let a flight settle, by start-up
  timing, into a rhythm in which the fleet ran one more tick before each answer: 25 ms later,
  though faster.)
* A lead of two ticks (50 ms, one period of a 20 Hz ground station) lets the fleet run the
  tick after a report while the ground station computes its answer, which then acts from
  T + 25 ms (or from T, if it arrives before the fleet has started that tick): faster, at the
  price of a reaction one tick later than a paced fleet's. (paper-seven-continuous over
  1000 s: both leads within 0.4 m of a paced 10x flight, with its closest pair and settling
  time.)
* (The setpoint's own ``time_boot_ms`` is not used: a ground station that ticks on one
  vehicle's report may send the others setpoints before it has read theirs, stamped one
  period older, and many do not stamp at all.)
* Gated are only the vehicles under a ground station's control: armed, in their external
  mode (OFFBOARD / GUIDED), radio up, and sent a setpoint since they entered that mode. A
  vehicle without a ground station, or in any other mode, never holds the fleet.
* A ground station that stops answering does not freeze the fleet: a vehicle that holds the
  fleet for ``timeout_s`` of wall time is *stalled*, no longer gated until its next setpoint,
  and sim time goes on, in real time while any vehicle is stalled: its offboard-loss failsafe
  trips after the same wall time it would for real, and a ground station that was only held up
  (a busy machine) answers again before it does.

``--speedup`` stays an upper bound on the pace (``--lockstep`` alone: no bound).
:class:`LockstepGate` is the pacing rule alone, with no I/O; :class:`sitl_sim.fleet.SitlFleet`
feeds it the setpoints and waits on it.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

DEFAULT_LEAD_S = 0.025
DEFAULT_TIMEOUT_S = 0.5


class LockstepGate:
    """Which vehicles hold the next tick, from the setpoint times each vehicle was sent.

    Args:
        count: number of vehicles.
        lead_s: how far past a gated vehicle's setpoint time a tick may start, s of sim time.
        timeout_s: wall seconds one vehicle may hold the fleet before it is stalled.
    """

    def __init__(self, count: int, *, lead_s: float = DEFAULT_LEAD_S, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        if not (math.isfinite(lead_s) and lead_s >= 0):
            raise ValueError(f"lock-step lead must be a number of seconds >= 0, got {lead_s!r}")
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"lock-step timeout must be a positive number of seconds, got {timeout_s!r}")
        self.lead_s = lead_s
        self.timeout_s = timeout_s
        self.setpoint_s = [-math.inf] * count
        self.stalled = [False] * count
        self.stalls = 0
        self.waited_wall_s = 0.0

    def note_setpoint(self, index: int, now_s: float) -> None:
        """Vehicle ``index`` received a setpoint at sim time ``now_s``."""
        self.setpoint_s[index] = now_s
        self.stalled[index] = False

    def forget(self, index: int) -> None:
        """Vehicle ``index`` left its external mode: setpoints from before do not count if it comes back."""
        self.setpoint_s[index] = -math.inf
        self.stalled[index] = False

    def holding(self, now_s: float, gated: Sequence[bool]) -> list[int]:
        """The vehicles that hold the tick at sim time ``now_s`` (``gated[i]``: under a GCS's control)."""
        bound = now_s - self.lead_s - 1e-9
        setpoint_s, stalled = self.setpoint_s, self.stalled
        return [i for i, g in enumerate(gated)
                if g and not stalled[i] and -math.inf < setpoint_s[i] < bound]

    def stall(self, indices: Sequence[int]) -> None:
        """Stop waiting for these vehicles until their next setpoint (their GCS timed out)."""
        for i in indices:
            if not self.stalled[i]:
                self.stalled[i] = True
                self.stalls += 1
