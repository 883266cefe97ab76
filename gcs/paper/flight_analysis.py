"""What a formation flight did, from its metrics (:mod:`gcs.record.metrics`): when the swarm gathered
and settled, when the leader reached the target, how close it came to the obstacles, and the
shape it ended in. Pure numpy; reads only the metrics dict, so an offline run and a MAVLink
flight are analysed alike.

Everything is computed from the downsampled ``trajectory`` (one sample a second by default).
The words (gathered, steady, stable at, settled, reached) are those of
:mod:`gcs.record.definitions`, applied here to the trajectory; besides them:

* **gathered from**: the time from which the fleet stays gathered to the end.
* **accompanied**: every member has another vehicle within r^α, weaker than gathered.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.record import definitions
from gcs.record.definitions import (DEFAULT_ALTITUDE_CAPTURE_M, DEFAULT_REACH_M, DEFAULT_SETTLE_BAND_M,
                                    DEFAULT_SETTLE_HOLD_S, DEFAULT_STEADY_WINDOW_S, first_time, holds_from)


class AnalysisError(ValueError):
    """The metrics hold no trajectory that can be analysed; the message says why."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Track:
    """The trajectory of a run as arrays.

    Attributes:
        t_s: sample times (T,), s since the formation start.
        pos_m: positions (T, N, 3), fleet frame, m.
        target_m: target positions (T, 3), m.
        obstacles_m: obstacle positions (T, M, 3), m.
        leader: leader index.
    """

    t_s: np.ndarray
    pos_m: np.ndarray
    target_m: np.ndarray
    obstacles_m: np.ndarray
    leader: int

    @classmethod
    def from_metrics(cls, metrics: dict[str, Any]) -> Track:
        """The ``trajectory`` of a metrics dict.

        Raises:
            AnalysisError: no trajectory, or an unreadable one.
        """
        try:
            samples = metrics["trajectory"]
            t = np.array([s["t_s"] for s in samples], dtype=float)
            pos = np.array([s["pos_m"] for s in samples], dtype=float).reshape(len(samples), -1, 3)
            target = np.array([s["target_m"] for s in samples], dtype=float).reshape(len(samples), 3)
            obstacles = np.array([s.get("obstacles_m", []) for s in samples], dtype=float).reshape(
                len(samples), -1, 3)
        except (KeyError, TypeError, ValueError) as exc:
            raise AnalysisError(f"the metrics hold no readable trajectory: {exc}") from None
        if t.size == 0:
            raise AnalysisError("the metrics hold no trajectory sample")
        return cls(t_s=t, pos_m=pos, target_m=target, obstacles_m=obstacles, leader=int(metrics.get("leader", 0)))

    @property
    def vehicles(self) -> int:
        return self.pos_m.shape[1]

    def distances_m(self) -> np.ndarray:
        """Distance between every two vehicles at every sample, (T, N, N), m."""
        diff = self.pos_m[:, :, None, :] - self.pos_m[:, None, :, :]
        return np.sqrt((diff * diff).sum(axis=3))

    def pair_distances_m(self) -> np.ndarray:
        """Distance of every pair i < j (in ``np.triu_indices`` order) at every sample, (T, P), m."""
        i, j = np.triu_indices(self.vehicles, 1)
        return self.distances_m()[:, i, j]

    def leader_target_m(self) -> np.ndarray:
        """Leader-target distance at every sample, (T,), m."""
        return np.linalg.norm(self.pos_m[:, self.leader] - self.target_m, axis=1)


def connected_mask(track: Track, radius_m: float) -> np.ndarray:
    """(T,) bool: the fleet is gathered, its ``radius_m`` proximity graph (leader included) connected."""
    return definitions.connected_mask(track.distances_m(), radius_m, track.leader)


def accompanied_mask(track: Track, radius_m: float) -> np.ndarray:
    """(T,) bool: every member has another vehicle (member or leader) within ``radius_m``."""
    d = track.distances_m()
    n = track.vehicles
    d[:, np.arange(n), np.arange(n)] = np.inf
    near = (d <= radius_m).any(axis=2)
    members = np.arange(n) != track.leader
    return near[:, members].all(axis=1)


def settled_time_s(track: Track, *, band_m: float = DEFAULT_SETTLE_BAND_M,
                   hold_s: float = DEFAULT_SETTLE_HOLD_S) -> float | None:
    """When the formation settled (:func:`gcs.record.definitions.settled_time_s`); None without pairs or if not."""
    return definitions.settled_time_s(track.t_s, track.pair_distances_m(), band_m=band_m, hold_s=hold_s)


def first_steady_time_s(track: Track, *, band_m: float = DEFAULT_SETTLE_BAND_M,
                        window_s: float = DEFAULT_STEADY_WINDOW_S) -> float | None:
    """When the formation was first stable (:func:`gcs.record.definitions.first_steady_time_s`)."""
    return definitions.first_steady_time_s(track.t_s, track.pair_distances_m(), band_m=band_m, window_s=window_s)


@dataclass(frozen=True, kw_only=True)
class ObstaclePass:
    """The closest approach of the fleet to one obstacle: when, which vehicle, how close (m)."""

    t_s: float
    vehicle: int
    distance_m: float


def obstacle_passes(track: Track) -> list[ObstaclePass]:
    """The closest approach to each obstacle (any vehicle), in obstacle order."""
    passes = []
    for o in range(track.obstacles_m.shape[1]):
        gap = np.linalg.norm(track.pos_m - track.obstacles_m[:, o][:, None, :], axis=2)  # (T, N)
        k, i = np.unravel_index(int(np.argmin(gap)), gap.shape)
        passes.append(ObstaclePass(t_s=float(track.t_s[k]), vehicle=int(i), distance_m=float(gap[k, i])))
    return passes


@dataclass(frozen=True, kw_only=True)
class ObstacleDwell:
    """A vehicle's time inside the obstacles' r^β.

    Attributes:
        first_obstacle: the obstacle (0-based) whose r^β it entered first.
        entered_s: when, s.
        dwell_s: time inside any obstacle's r^β in all, s.
        mean_speed_mps: its mean speed over the samples inside, m/s.
        leader_mean_speed_mps: the leader's mean speed over the same samples, m/s.
    """

    first_obstacle: int
    entered_s: float
    dwell_s: float
    mean_speed_mps: float
    leader_mean_speed_mps: float


@dataclass(frozen=True, kw_only=True)
class FarthestMember:
    """The member that ends farthest from the leader, and what became of it.

    Attributes:
        vehicle: its index.
        start_m, closest_m, end_m: its distance to the leader at the start, at the closest and at the end, m.
        obstacle_count: obstacles in the run.
        dwell: its time inside the obstacles' r^β (None: it never came within r^β of one).
    """

    vehicle: int
    start_m: float
    closest_m: float
    end_m: float
    obstacle_count: int
    dwell: ObstacleDwell | None


def farthest_member(track: Track, r_beta_m: float) -> FarthestMember:
    """:class:`FarthestMember` of a run with at least one member."""
    leader = track.pos_m[:, track.leader]
    members = [i for i in range(track.vehicles) if i != track.leader]
    far = max(members, key=lambda i: float(np.linalg.norm(track.pos_m[-1, i] - leader[-1])))
    to_leader = np.linalg.norm(track.pos_m[:, far] - leader, axis=1)
    dwell = None
    if track.obstacles_m.shape[1]:
        gap = np.linalg.norm(track.pos_m[:, far][:, None, :] - track.obstacles_m, axis=2)  # (T, M)
        inside = (gap <= r_beta_m).any(axis=1)
        if inside.any():
            k = int(np.argmax(inside))
            speed = np.linalg.norm(np.diff(track.pos_m[:, far], axis=0), axis=1) / np.diff(track.t_s)
            leader_speed = np.linalg.norm(np.diff(leader, axis=0), axis=1) / np.diff(track.t_s)
            dwell = ObstacleDwell(
                first_obstacle=int(np.argmin(gap[k])), entered_s=float(track.t_s[k]),
                dwell_s=float(inside.sum()) * float(np.median(np.diff(track.t_s))) if track.t_s.size > 1 else 0.0,
                mean_speed_mps=float(speed[inside[1:]].mean()),
                leader_mean_speed_mps=float(leader_speed[inside[1:]].mean()))
    return FarthestMember(vehicle=far, start_m=float(to_leader[0]), closest_m=float(to_leader.min()),
                          end_m=float(to_leader[-1]), obstacle_count=int(track.obstacles_m.shape[1]), dwell=dwell)


def hexagon_distances_m(r0_m: float) -> np.ndarray:
    """The 21 pair distances of Fig. 1b's configuration, a centre and six vehicles r0 around it, sorted."""
    angles = np.arange(6) * np.pi / 3.0
    points = np.vstack(([0.0, 0.0], r0_m * np.column_stack((np.cos(angles), np.sin(angles)))))
    i, j = np.triu_indices(7, 1)
    return np.sort(np.linalg.norm(points[i] - points[j], axis=1))


def fig1_distances_m(vehicles: int, r0_m: float) -> np.ndarray | None:
    """Sorted pair distances of Fig. 1's configuration for ``vehicles`` robots, if it shows one.

    Fig. 1a (three robots) is read as the equilateral triangle of side r0^α, Fig. 1b (seven) as
    the hexagon of :func:`hexagon_distances_m`; None for other fleet sizes.
    """
    if vehicles == 3:
        return np.full(3, r0_m)
    if vehicles == 7:
        return hexagon_distances_m(r0_m)
    return None


@dataclass(frozen=True, kw_only=True)
class FlightSummary:
    """The numbers the reproduction reports for one run (None: not applicable or never).

    Attributes:
        sim_time_s: formation time flown, s.
        min_pair_m, min_obstacle_m, leader_target_final_m, max_altitude_error_m, max_tilt_deg:
            as in the metrics (:mod:`gcs.record.metrics`).
        max_overshoot_m: highest any vehicle went above z_d, m (≤ 0: never above).
        altitude_reached_s: first time every vehicle was within ``altitude_band_m`` of z_d, s.
        reached_s: first time the leader was within ``reach_m`` of the target, s.
        gathered_s: first time the fleet was gathered (connected r^α graph), s.
        gathered_from_s: the time from which it stayed gathered to the end, s.
        accompanied_s: first time every member had another vehicle within r^α, s.
        member_links_at_start: member-member pairs within r^α at t = 0.
        first_steady_s: first time the formation was steady over the window, s.
        settled_s: when it settled for good (module docstring), s.
        obstacle_passes: closest approach to each obstacle.
        final_pairs_m: pair distances at the end, sorted, m.
        leader_member_final_m: leader-member distances at the end, sorted, m.
        fig1_deviation_m: largest difference between the sorted final pair distances and
            Fig. 1's configuration (:func:`fig1_distances_m`), m.
        pairs_at_r0: pairs within the settle band of r0^α at the end.
        final_pos_m: positions at the end (N, 3), m.
    """

    sim_time_s: float
    min_pair_m: float | None
    min_obstacle_m: float | None
    leader_target_final_m: float | None
    max_altitude_error_m: float | None
    max_tilt_deg: float | None
    max_overshoot_m: float
    altitude_reached_s: float | None
    reached_s: float | None
    gathered_s: float | None
    gathered_from_s: float | None
    accompanied_s: float | None
    member_links_at_start: int
    first_steady_s: float | None
    settled_s: float | None
    obstacle_passes: tuple[ObstaclePass, ...]
    final_pairs_m: tuple[float, ...]
    leader_member_final_m: tuple[float, ...]
    fig1_deviation_m: float | None
    pairs_at_r0: int
    final_pos_m: np.ndarray


def summarise(metrics: dict[str, Any], *, band_m: float = DEFAULT_SETTLE_BAND_M, hold_s: float = DEFAULT_SETTLE_HOLD_S,
              window_s: float = DEFAULT_STEADY_WINDOW_S, reach_m: float = DEFAULT_REACH_M,
              altitude_band_m: float = DEFAULT_ALTITUDE_CAPTURE_M) -> FlightSummary:
    """The :class:`FlightSummary` of a run's metrics (r0^α, r^α and z_d from the metrics).

    Raises:
        AnalysisError: the metrics hold no trajectory or lack ``r_alpha_m``.
    """
    track = Track.from_metrics(metrics)
    try:
        r0, ra, z_d = float(metrics["r0_alpha_m"]), float(metrics["r_alpha_m"]), float(metrics["z_d_m"])
    except (KeyError, TypeError) as exc:
        raise AnalysisError(f"the metrics lack the scenario fields: {exc}") from None
    n = track.vehicles
    swarm = n > 1
    d0 = track.distances_m()[0]
    members = [i for i in range(n) if i != track.leader]
    links = sum(1 for a in members for b in members if a < b and d0[a, b] <= ra)
    pairs_end = np.sort(track.pair_distances_m()[-1])
    leader_members = np.sort(np.linalg.norm(track.pos_m[-1, members] - track.pos_m[-1, track.leader], axis=1))
    fig1 = fig1_distances_m(n, r0)
    connected = connected_mask(track, ra) if swarm else None
    return FlightSummary(
        sim_time_s=float(metrics["sim_time_s"]),
        min_pair_m=metrics.get("min_pair_distance_m"),
        min_obstacle_m=metrics.get("min_obstacle_distance_m"),
        leader_target_final_m=metrics.get("leader_target_distance_final_m"),
        max_altitude_error_m=metrics.get("max_altitude_error_m"),
        max_tilt_deg=metrics.get("max_tilt_deg"),
        max_overshoot_m=float((track.pos_m[:, :, 2] - z_d).max()),
        altitude_reached_s=first_time(track.t_s, (np.abs(track.pos_m[:, :, 2] - z_d) <= altitude_band_m).all(axis=1)),
        reached_s=first_time(track.t_s, track.leader_target_m() <= reach_m),
        gathered_s=first_time(track.t_s, connected) if connected is not None else None,
        gathered_from_s=holds_from(track.t_s, connected) if connected is not None else None,
        accompanied_s=first_time(track.t_s, accompanied_mask(track, ra)) if swarm else None,
        member_links_at_start=links,
        first_steady_s=first_steady_time_s(track, band_m=band_m, window_s=window_s) if swarm else None,
        settled_s=settled_time_s(track, band_m=band_m, hold_s=hold_s) if swarm else None,
        obstacle_passes=tuple(obstacle_passes(track)),
        final_pairs_m=tuple(float(d) for d in pairs_end),
        leader_member_final_m=tuple(float(d) for d in leader_members),
        fig1_deviation_m=float(np.abs(pairs_end - fig1).max()) if fig1 is not None else None,
        pairs_at_r0=int((np.abs(pairs_end - r0) <= band_m).sum()),
        final_pos_m=track.pos_m[-1].copy(),
    )


def end_difference_m(a: dict[str, Any], b: dict[str, Any]) -> float | None:
    """Largest distance between a vehicle's positions in two runs at the last time both reached, m.

    The runs' trajectories are compared at the sample of ``b`` nearest to the end of ``a``
    (None if ``b`` did not get that far or the fleets differ).
    """
    ta, tb = Track.from_metrics(a), Track.from_metrics(b)
    if ta.vehicles != tb.vehicles:
        return None
    t_end = min(ta.t_s[-1], tb.t_s[-1])
    ka = int(np.argmin(np.abs(ta.t_s - t_end)))
    kb = int(np.argmin(np.abs(tb.t_s - t_end)))
    if abs(ta.t_s[ka] - tb.t_s[kb]) > 1e-6:
        return None
    return float(np.linalg.norm(ta.pos_m[ka] - tb.pos_m[kb], axis=1).max())
