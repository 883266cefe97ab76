"""The live world of one flight: the tracks the links report, routed to the target and the obstacles.

:class:`LiveWorld` takes every :class:`~gcs.environment.tracks.Observation` with the time it
arrived, on the world's clock (the leader's vehicle time in ``gcs run``, formation time offline;
:attr:`LiveWorld.clock_origin_s` is formation time 0 on it), and gives each tick its
:class:`~gcs.formation.controller.Surroundings`:

* the **target** of eq. (6)-(9): the scenario's scripted model, or with ``[target] kind = "live"``
  the track of the scenario's source (FOLLOW_TARGET of a system id, or of the first sender
  heard; or GLOBAL_POSITION_INT of a system id), held while lost (:mod:`gcs.environment.live_target`);
* the **obstacles** of eq. (10)-(12), (19)-(21): the scenario's scripted ones, then every other
  track (ADS-B aircraft, MAVLink vehicles outside the formation), each with its estimated
  velocity in the damping term and its radius of influence r^β by source. The formation's own
  vehicles are never obstacles; FOLLOW_TARGET senders other than the target are not tracked.

Radius defaults (``[environment]``, :class:`gcs.scenarios.live.Environment`): ADS-B traffic
150 m, MAVLink vehicles the field's r^β. Why 150 m: manned aircraft fly at 30-70 m/s; the
damping term can only brake a vehicle that sees the obstacle coming, and at the swarm's
speeds (a few m/s) the repulsion needs the intruder in range several seconds before its
closest point, while the ADS-B position itself is only good to tens of metres (NACp 8: < 93 m).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs.environment.live_target import TrackedTarget
from gcs.environment.tracks import DROP_REASONS, Observation, Track, TrackTable, TrackView
from gcs.formation.controller import Surroundings, scripted_surroundings
from gcs.scenarios.scenario import Scenario
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION


class LiveWorld:
    """Targets and obstacles from the links, for one scenario.

    Args:
        scenario: its ``live_target``, ``traffic`` and ``environment`` say what is tracked and how.
        formation_system_ids: the formation's own vehicles (never obstacles).
        latency_s: the links' one-way latency floor, s (see :mod:`gcs.environment.sender_clock`).
    """

    def __init__(self, scenario: Scenario, *, formation_system_ids: frozenset[int] | set[int] = frozenset(),
                 latency_s: float = 0.0) -> None:
        self.scenario = scenario
        self.spec = scenario.live_target
        env = self.environment = scenario.environment
        self.formation_system_ids = frozenset(formation_system_ids)
        self.clock_origin_s = 0.0
        self._radius = {(traffic.source, traffic.ident): env.radius_m(traffic) for traffic in scenario.traffic}
        self._default_radius = {SOURCE_ADSB: env.traffic_radius_m, SOURCE_GLOBAL_POSITION: env.vehicle_radius_m}
        self.table = TrackTable(max_speed_mps=self._max_speed_mps, timeout_s=env.track_timeout_s, latency_s=latency_s)
        self.target = TrackedTarget(lost_after_s=self.spec.lost_after_s) if self.spec is not None else None
        self._target_key: tuple[str, int] | None = (
            None if self.spec is None or self.spec.system_id is None else (self.spec.source, self.spec.system_id))
        self.closest_m: dict[tuple[str, int], float] = {}
        self.ignored = 0

    def _max_speed_mps(self, key: tuple[str, int]) -> float:
        if self.spec is not None and self._is_target(key):
            return self.spec.max_speed_mps
        return self.environment.max_track_speed_mps

    def _is_target(self, key: tuple[str, int]) -> bool:
        return key == self._target_key

    def observe(self, obs: Observation, arrival_s: float) -> str | None:
        """Take one report, arrived at ``arrival_s`` (world clock); returns why it was dropped or
        ignored ("own", "not tracked", or a :data:`gcs.environment.tracks.DROP_REASONS` one), None if taken."""
        key = obs.key
        if obs.source == SOURCE_GLOBAL_POSITION and obs.ident in self.formation_system_ids:
            return "own"
        if obs.source == SOURCE_FOLLOW_TARGET:
            spec = self.spec
            if spec is None or spec.source != SOURCE_FOLLOW_TARGET:
                self.ignored += 1
                return "not tracked"
            if self._target_key is None:
                self._target_key = key  # the first FOLLOW_TARGET sender heard is the target
            elif key != self._target_key:
                self.ignored += 1
                return "not tracked"
        return self.table.observe(obs, arrival_s)

    def count_invalid(self) -> None:
        """Count a report that failed its plausibility check before it became an observation."""
        self.table.count_invalid()

    def _target_track(self) -> Track | None:
        return None if self._target_key is None else self.table.tracks.get(self._target_key)

    def obstacle_tracks(self) -> list[Track]:
        """Every track that is an obstacle now, in (source, ident) order."""
        return [track for key, track in sorted(self.table.tracks.items()) if not self._is_target(key)]

    def radius_m(self, track: Track) -> float:
        """r^β of ``track``, m: the scenario's for its traffic entry, else its source's default."""
        key = (track.source, track.ident)
        return self._radius.get(key, self._default_radius.get(track.source, self.scenario.field.r_beta_m))

    def surroundings(self, t_s: float, leader_pos_m: np.ndarray) -> Surroundings:
        """The target and every obstacle at ``t_s`` (world clock), with the leader at ``leader_pos_m``.

        Drops the tracks silent for longer than the environment's timeout first, and decides
        whether the live target is lost (:class:`TrackedTarget`): call it once per tick, in time order.
        """
        self.table.expire(t_s)
        scripted = scripted_surroundings(self.scenario, t_s - self.clock_origin_s)
        if self.target is not None:
            self.target.update(t_s, self._target_track(), leader_pos_m)
            target_pos, target_vel = self.target.position_m(t_s), self.target.velocity_mps(t_s)
        else:
            target_pos, target_vel = scripted.target_pos_m, scripted.target_vel_mps
        tracks = self.obstacle_tracks()
        pos = [scripted.obstacle_pos_m]
        vel = [scripted.obstacle_vel_mps]
        radius = [np.full(scripted.obstacle_pos_m.shape[0], self.scenario.field.r_beta_m)]
        if tracks:
            states = [track.state_at(t_s) for track in tracks]
            pos.append(np.array([p for p, _ in states]))
            vel.append(np.array([v for _, v in states]))
            radius.append(np.array([self.radius_m(track) for track in tracks]))
        return Surroundings(target_pos_m=target_pos, target_vel_mps=target_vel, obstacle_pos_m=np.concatenate(pos),
                            obstacle_vel_mps=np.concatenate(vel), obstacle_radius_m=np.concatenate(radius))

    def note_fleet(self, t_s: float, pos_m: np.ndarray, active: np.ndarray) -> None:
        """Keep each obstacle track's closest approach to an active vehicle, from the fleet at ``t_s``."""
        live = np.asarray(pos_m)[np.asarray(active, dtype=bool)]
        if not live.size:
            return
        for track in self.obstacle_tracks():
            p, _ = track.state_at(t_s)
            d = float(np.sqrt(((live - p) ** 2).sum(axis=1)).min())
            key = (track.source, track.ident)
            self.closest_m[key] = min(self.closest_m.get(key, math.inf), d)

    def views(self, t_s: float) -> tuple[TrackView, ...]:
        """Every track as shown at ``t_s`` (world clock), the target's first."""
        tracks = sorted(self.table.tracks.items(), key=lambda item: (not self._is_target(item[0]), item[0]))
        return tuple(self.table.view(track, t_s) for _, track in tracks)

    @property
    def target_lost(self) -> bool:
        return self.target is not None and self.target.lost

    def summary(self, end_s: float) -> dict[str, Any]:
        """The live world's metrics at ``end_s`` (world clock), times in formation time."""
        counts = self.table.counts
        origin = self.clock_origin_s
        target: dict[str, Any] | None = None
        if self.target is not None and self.spec is not None:
            target = {"source": self.spec.source,
                      "system_id": None if self._target_key is None else self._target_key[1],
                      "first_heard_s": None if self.target.first_heard_s is None
                      else round(self.target.first_heard_s - origin, 3),
                      "lost_time_s": round(self.target.lost_time_s(end_s), 3),
                      "lost": [[round(a - origin, 3), None if b is None else round(b - origin, 3)]
                               for a, b in self.target.losses]}  # type: ignore[operator]
        return {"tracks_seen": len(self.table.seen), "tracks_timed_out": counts.timed_out,
                "tracks_started": counts.started, "reports_accepted": counts.accepted,
                "reports_dropped": {reason: counts.dropped[reason] for reason in DROP_REASONS},
                "reports_ignored": self.ignored, "target": target,
                "closest_approach_m": {f"{source}:{ident}": round(d, 3)
                                       for (source, ident), d in sorted(self.closest_m.items())}}
