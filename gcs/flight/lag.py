"""Whether the ground station keeps up with the vehicles: the lag of its answers, in vehicle time.

A formation tick answers the position reports of its due time T. When its setpoints go out
only after the leader has already reported T + one period, the vehicles flew on for that
period on the previous setpoints: the formation reacts a period or more late. Nothing
fails (the setpoint rate stays up, no failsafe trips), but the law is sensitive to that
delay: paper-seven-continuous on a fleet paced at 40x, whose ground station falls behind
like this, ends with pairs 0.1 m apart where a paced 10x flight keeps 13.2 m. So the run
says so when it falls behind, judged over windows of :data:`WINDOW_TICKS` ticks, and when it
has caught up for :data:`CATCH_UP_WINDOWS` windows in a row (a run on the edge would
otherwise say both every few seconds). The first window is not judged: at the start the
ground station catches up with vehicles that flew on while it set the formation up (at 16.7x,
the demo's pace, its first 30 ticks or so). No I/O: :class:`AnswerLag` returns the message.
"""
from __future__ import annotations

from gcs.defaults import LATE_FRACTION

WINDOW_TICKS = 100  # 5 s of formation time at 20 Hz
CATCH_UP_WINDOWS = 6  # caught up after this many windows in a row under LATE_FRACTION (30 s)


class AnswerLag:
    """Counts the ticks answered a period or more late; says when the run falls behind and has caught up.

    Args:
        period_s: the formation period, s of vehicle time.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.late_ticks = 0
        self.judged_ticks = 0  # after the first window, as the warnings are
        self.judged_late_ticks = 0
        self.worst_s = 0.0
        self.behind = False
        self.behind_windows = 0
        self._on_time_windows = 0
        self._windows = 0
        self._window_late = 0
        self._window_ticks = 0
        self._window_worst_s = 0.0

    def figures(self) -> dict[str, float | int]:
        """What the metrics keep of it: the ticks judged (after the first window) and those of them
        answered late, the late ticks in all, the windows judged behind, the worst lag (s)."""
        return {"ticks": self.judged_ticks, "late_ticks": self.judged_late_ticks, "late_ticks_in_all": self.late_ticks,
                "behind_windows": self.behind_windows, "worst_s": round(self.worst_s, 4)}

    def note(self, due_s: float, newest_report_s: float) -> str | None:
        """The tick due at ``due_s`` sent its setpoints when the newest report was of ``newest_report_s``
        (fleet clock, s). Returns a message when the run falls behind, or has caught up, else None."""
        lag_s = newest_report_s - due_s
        late = lag_s >= self.period_s - 1e-6
        if self._windows:
            self.judged_ticks += 1
            self.judged_late_ticks += late
        if late:
            self.late_ticks += 1
            self._window_late += 1
            self.worst_s = max(self.worst_s, lag_s)
            self._window_worst_s = max(self._window_worst_s, lag_s)
        self._window_ticks += 1
        if self._window_ticks < WINDOW_TICKS:
            return None
        late, worst = self._window_late, self._window_worst_s
        self._window_late = self._window_ticks = 0
        self._window_worst_s = 0.0
        self._windows += 1
        if self._windows == 1:
            return None
        if late >= LATE_FRACTION * WINDOW_TICKS:
            self.behind_windows += 1
            self._on_time_windows = 0
            if self.behind:
                return None
            self.behind = True
            return (f"the ground station is behind the vehicles: {late} of the last {WINDOW_TICKS} ticks sent their "
                    f"setpoints after the next report had come (up to {worst * 1e3:.0f} ms of vehicle time late), so "
                    "the formation reacts late; slow the fleet (a lower --speedup, or --lockstep)")
        self._on_time_windows += 1
        if not self.behind or self._on_time_windows < CATCH_UP_WINDOWS:
            return None
        self.behind = False
        return (f"the ground station keeps up with the vehicles again ({CATCH_UP_WINDOWS * WINDOW_TICKS} ticks with "
                f"fewer than {LATE_FRACTION:.0%} late; {self.late_ticks} late in all)")
