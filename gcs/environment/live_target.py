"""The live target: the TargetModel (:mod:`gcs.formation.targets`) of a tracked body, and what
the formation does when it goes quiet (issue 18, item 3).

While the target's track has a sample younger than ``lost_after_s``, p_t and v_t of eq. (6)-(9)
are the track's estimate extrapolated to t (:mod:`gcs.environment.track_filter`). Once it is
older, the target is *lost*: p_t becomes the leader's position at that moment and v_t zero, so
the target term brakes the leader to a stop where it is, and the members, who follow the leader
(22)-(23), keep their distances around it. The next accepted report ends the loss: the formation
resumes the chase. Until the target is first heard the leader holds too (at its first position);
that wait is kept as :attr:`TrackedTarget.first_heard_s`, not as a loss. Each loss after it is kept
as [start, end] for the metrics.
"""
from __future__ import annotations

import math

import numpy as np

from gcs.environment.tracks import Track


class TrackedTarget:
    """The target p_t(t), v_t(t) of eq. (6)-(9) from a track, held while it is lost.

    Call :meth:`update` once per tick, before the law reads :meth:`position_m` and :meth:`velocity_mps`.

    Args:
        lost_after_s: the target is lost when its newest sample is older than this, s.
    """

    def __init__(self, *, lost_after_s: float) -> None:
        if not (math.isfinite(lost_after_s) and lost_after_s > 0):
            raise ValueError(f"lost_after_s must be a positive number of seconds, got {lost_after_s!r}")
        self.lost_after_s = lost_after_s
        self.track: Track | None = None
        self.lost = True
        self.losses: list[list[float | None]] = []  # [start, end (None: still lost)], clock of update()
        self.first_heard_s: float | None = None  # when a fresh report first led it
        self._hold_m = np.zeros(3)
        self._waiting_since_s = -math.inf  # when the wait for a first report started holding

    def update(self, t_s: float, track: Track | None, leader_pos_m: np.ndarray) -> None:
        """Decide at ``t_s`` whether ``track`` (None: not heard yet, or dropped) still leads the target;
        on a loss the leader holds at ``leader_pos_m``."""
        self.track = track
        fresh = track is not None and t_s - track.last_s <= self.lost_after_s
        if self.first_heard_s is None:
            if not fresh:  # waiting for its first report: hold where the leader first was
                if not math.isfinite(self._waiting_since_s):
                    self._hold_m = np.array(leader_pos_m, dtype=float)
                    self._waiting_since_s = t_s
                return
            self.first_heard_s = t_s
        if fresh and self.lost:
            self.lost = False
            if self.losses:
                self.losses[-1][1] = t_s
        elif not fresh and not self.lost:
            self.lost = True
            self._hold_m = np.array(leader_pos_m, dtype=float)
            self.losses.append([t_s, None])

    def position_m(self, t_s: float) -> np.ndarray:
        """p_t (3,), m: the track's estimate, or the hold point while lost."""
        if self.lost or self.track is None:
            return self._hold_m.copy()
        return self.track.state_at(t_s)[0]

    def velocity_mps(self, t_s: float) -> np.ndarray:
        """v_t (3,), m/s: the track's estimate, or zero while lost."""
        if self.lost or self.track is None:
            return np.zeros(3)
        return self.track.state_at(t_s)[1]

    def lost_time_s(self, end_s: float) -> float:
        """Time the target was lost up to ``end_s``, s."""
        return sum((end_s if stop is None else stop) - start for start, stop in self.losses)  # type: ignore[operator]
