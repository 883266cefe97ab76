"""The track table: every body the links report, each with its filter, checked before it is believed.

An :class:`Observation` is one report in the fleet frame (:mod:`gcs.environment.reports` makes
them from MAVLink). The table keeps one :class:`Track` per (source, ident) and takes a report
only if it is plausible:

* *invalid* (NaN, a latitude beyond ±90°, ...): dropped by the caller before it gets here
  and counted with :meth:`TrackTable.count_invalid`;
* *jump*: it implies a speed above the source's limit since the track's last sample;
* *duplicate*: not newer than the track's last sample by :data:`MIN_SAMPLE_GAP_S` (a reordered
  packet), or the same position as the last one taken within :data:`DUPLICATE_WINDOW_S` (one ADS-B
  aircraft forwarded by every vehicle of the fleet: the copies arrive a telemetry period apart).

Dropped reports are counted per reason and change nothing. A track that stops reporting is
extrapolated at its last velocity for ``timeout_s`` of formation time after its last sample,
then dropped (and counted); its next report starts a new track.
"""
from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gcs.environment.sender_clock import SenderClock
from gcs.environment.track_filter import AlphaBetaFilter, FilterGains

MIN_SAMPLE_GAP_S = 0.02  # reports of one body closer in time than this are one report, heard twice
# The same position again within this is the same report forwarded again; a body that stands still
# and reports at 2 Hz or slower is not one.
DUPLICATE_WINDOW_S = 0.2
DROP_REASONS = ("invalid", "jump", "duplicate")


@dataclass(frozen=True, kw_only=True, eq=False)
class Observation:
    """One report of a body, in the fleet frame.

    Attributes:
        source: what reported it (``protocol.track_report.SOURCE_*``).
        ident: the sender's system id, or the aircraft's ICAO address.
        pos_m: position (3,), fleet frame ENU, m.
        vel_mps: velocity (3,), ENU, m/s; None when the report carries none.
        stamp_s: the sender's own time of the sample, s (None: not stamped, see ``age_s``).
        age_s: how old the sample already was when sent (ADS-B's time since last contact), s.
        callsign: the aircraft's callsign, if any.
    """

    source: str
    ident: int
    pos_m: np.ndarray
    vel_mps: np.ndarray | None
    stamp_s: float | None
    age_s: float = 0.0
    callsign: str = ""

    @property
    def key(self) -> tuple[str, int]:
        return self.source, self.ident


@dataclass(kw_only=True, eq=False)
class Track:
    """One tracked body: its filter, when it was first and last sampled (formation time, s)."""

    source: str
    ident: int
    callsign: str
    filter: AlphaBetaFilter
    first_s: float
    last_report_m: np.ndarray
    accepted: int = 1

    @property
    def last_s(self) -> float:
        return self.filter.t_s

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and velocity (3,) at ``t_s``, extrapolated from the last sample."""
        return self.filter.predict(t_s)


@dataclass(frozen=True, kw_only=True)
class TrackView:
    """What a display and the metrics show of a track at one time."""

    source: str
    ident: int
    callsign: str
    pos_m: tuple[float, float, float]
    vel_mps: tuple[float, float, float]
    age_s: float


@dataclass(kw_only=True)
class TableCounts:
    """Reports accepted and dropped (by reason), tracks started and timed out."""

    accepted: int = 0
    dropped: collections.Counter[str] = field(default_factory=collections.Counter)
    started: int = 0
    timed_out: int = 0


class TrackTable:
    """Every body heard, by (source, ident).

    Args:
        max_speed_mps: the fastest a body may move between two samples, m/s, by (source, ident).
        timeout_s: a track unheard this long (formation time) is dropped.
        gains: the filters' gains.
        latency_s: the links' one-way latency floor, s (see :mod:`gcs.environment.sender_clock`).
    """

    def __init__(self, *, max_speed_mps: Callable[[tuple[str, int]], float], timeout_s: float, gains: FilterGains = FilterGains(),
                 latency_s: float = 0.0) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
        self.max_speed_mps = max_speed_mps
        self.timeout_s = timeout_s
        self.gains = gains
        self.latency_s = latency_s
        self.tracks: dict[tuple[str, int], Track] = {}
        self.counts = TableCounts()
        self._clocks: dict[tuple[str, int], SenderClock] = {}
        self.seen: set[tuple[str, int]] = set()

    def count_invalid(self) -> None:
        """Count a report dropped before it became an observation (it failed its plausibility check)."""
        self.counts.dropped["invalid"] += 1

    def sample_time_s(self, obs: Observation, arrival_s: float) -> float:
        """The formation time ``obs`` was sampled at: its stamp on our clock, or its arrival less its age."""
        if obs.stamp_s is None:
            return arrival_s - obs.age_s - self.latency_s
        clock = self._clocks.get(obs.key)
        if clock is None:
            clock = self._clocks[obs.key] = SenderClock(latency_s=self.latency_s)
        return clock.sample_time_s(obs.stamp_s, arrival_s)

    def observe(self, obs: Observation, arrival_s: float) -> str | None:
        """Take ``obs``, arrived at formation time ``arrival_s``; returns why it was dropped, or None."""
        t = self.sample_time_s(obs, arrival_s)
        track = self.tracks.get(obs.key)
        if track is not None and arrival_s - track.last_s > self.timeout_s:
            self._drop_track(obs.key)
            track = None
        if track is None:
            self.tracks[obs.key] = Track(source=obs.source, ident=obs.ident, callsign=obs.callsign,
                                         filter=AlphaBetaFilter(t, obs.pos_m, obs.vel_mps, gains=self.gains),
                                         first_s=t, last_report_m=np.asarray(obs.pos_m))
            self.seen.add(obs.key)
            self.counts.started += 1
            self.counts.accepted += 1
            return None
        reason = self._problem(track, obs, t)
        if reason is not None:
            self.counts.dropped[reason] += 1
            return reason
        track.filter.update(t, obs.pos_m, obs.vel_mps)
        track.last_report_m = np.asarray(obs.pos_m)
        track.accepted += 1
        if obs.callsign:
            track.callsign = obs.callsign
        self.counts.accepted += 1
        return None

    def _problem(self, track: Track, obs: Observation, t_s: float) -> str | None:
        dt = t_s - track.last_s
        if dt < MIN_SAMPLE_GAP_S or (dt < DUPLICATE_WINDOW_S and np.array_equal(obs.pos_m, track.last_report_m)):
            return "duplicate"
        limit = self.max_speed_mps(obs.key)
        last_pos, _ = track.state_at(track.last_s)
        if float(np.linalg.norm(np.asarray(obs.pos_m) - last_pos)) > limit * dt:
            return "jump"
        if obs.vel_mps is not None and float(np.linalg.norm(obs.vel_mps)) > limit:
            return "jump"
        return None

    def expire(self, t_s: float) -> list[Track]:
        """Drop the tracks unheard for longer than ``timeout_s`` at ``t_s``; returns them."""
        gone = [key for key, track in self.tracks.items() if t_s - track.last_s > self.timeout_s]
        return [self._drop_track(key) for key in gone]

    def _drop_track(self, key: tuple[str, int]) -> Track:
        self.counts.timed_out += 1
        return self.tracks.pop(key)

    def view(self, track: Track, t_s: float) -> TrackView:
        """``track`` as shown at ``t_s``: its extrapolated state and the age of its last sample."""
        pos, vel = track.state_at(t_s)
        return TrackView(source=track.source, ident=track.ident, callsign=track.callsign,
                         pos_m=tuple(float(x) for x in pos), vel_mps=tuple(float(x) for x in vel),  # type: ignore[arg-type]
                         age_s=max(0.0, t_s - track.last_s))
