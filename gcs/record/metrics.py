"""Flight metrics from fleet samples, however they arrive (offline run or MAVLink telemetry).

Feed :meth:`MetricsRecorder.record` one sample per control tick (time since the formation
start, positions in the fleet frame) and read :meth:`MetricsRecorder.result`, a JSON-able
dict. Distances are 3-D. Only active vehicles count: a lost vehicle's last position is
stale, so pairs and obstacle distances involving it are skipped while it is inactive.

Settling: ``formation_settled_time_s`` is when the formation **settled**, as
:mod:`gcs.record.definitions` defines the word (every pair, the leader's included, within
``settle_band_m`` of its final distance from then on, for at least ``settle_hold_s`` before the
end; null otherwise), on every sample. The pair distances of every sample are kept for this,
which costs N(N−1)/2 float32 per sample, in blocks of :data:`HISTORY_BLOCK_ROWS` samples: a
new block is allocated when the last one is full and nothing kept is ever copied (one array
that doubled when full copied its whole history at each doubling, 0.5 GB at a time at 250
vehicles, and stalled the flight), and the settled time and "steady" are judged block by block.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.distance import pdist

from gcs.record.definitions import (DEFAULT_ALTITUDE_CAPTURE_M, DEFAULT_SETTLE_BAND_M, DEFAULT_SETTLE_HOLD_S,
                                    settled_from, within_band)

if TYPE_CHECKING:
    from gcs.scenarios.scenario import Scenario

DEFAULT_TRAJECTORY_INTERVAL_S = 1.0
HISTORY_BLOCK_ROWS = 256  # samples a block of the pair history holds (12.8 s at 20 Hz; 32 MB at 250 vehicles, 511 MB at 1000)


_EMPTY = np.empty((0, 3))
# (t_s, pos_m, target_m, active, obstacles_m) of one recorded sample.
_Sample = tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _json_float(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def scenario_fields(scenario: Scenario) -> dict[str, Any]:
    """What the figures need of the scenario, for a metrics dict: leader, z_d, limits, r0^α and r^α."""
    return {"leader": scenario.leader, "z_d_m": scenario.z_d_m, "safety_distance_m": scenario.safety_distance_m,
            "min_obstacle_clearance_m": scenario.min_obstacle_clearance_m,
            "r0_alpha_m": scenario.field.r0_alpha_m, "r_alpha_m": scenario.field.r_alpha_m}


def _trajectory_entry(sample: _Sample) -> dict[str, Any]:
    t_s, pos, target, live, obstacles = sample
    entry: dict[str, Any] = {"t_s": t_s, "pos_m": pos.round(3).tolist(), "target_m": target.round(3).tolist(),
                             "active": live.tolist()}
    if obstacles.shape[0]:
        entry["obstacles_m"] = obstacles.round(3).tolist()
    return entry


class MetricsRecorder:
    """Accumulates the metrics of one formation flight.

    Args:
        scenario: scenario name, copied into the result.
        vehicles: fleet size N.
        z_d_m: flight altitude for ``max_altitude_error_m``, m.
        trajectory_interval_s: period of the downsampled trajectory, s.
        settle_band_m: tolerance of ``formation_settled_time_s``, m.
        settle_hold_s: how long it must hold before the end to count, s.
        altitude_capture_m: a vehicle counts as arrived at z_d within this, m.
    """

    def __init__(self, *, scenario: str, vehicles: int, z_d_m: float,
                 trajectory_interval_s: float = DEFAULT_TRAJECTORY_INTERVAL_S,
                 settle_band_m: float = DEFAULT_SETTLE_BAND_M, settle_hold_s: float = DEFAULT_SETTLE_HOLD_S,
                 altitude_capture_m: float = DEFAULT_ALTITUDE_CAPTURE_M) -> None:
        if vehicles < 1:
            raise ValueError(f"vehicles must be at least 1, got {vehicles}")
        if not trajectory_interval_s > 0:
            raise ValueError(f"trajectory_interval_s must be positive, got {trajectory_interval_s!r}")
        self.scenario = scenario
        self.vehicles = vehicles
        self.z_d_m = z_d_m
        self.trajectory_interval_s = trajectory_interval_s
        self.settle_band_m = settle_band_m
        self.settle_hold_s = settle_hold_s
        self.altitude_capture_m = altitude_capture_m
        self.setpoints_sent = 0
        self.telemetry_received = 0
        self._pair_i, self._pair_j = np.triu_indices(vehicles, 1)
        self._times: list[float] = []
        self._pair_blocks: list[np.ndarray] = []
        self._min_pair = math.inf
        self._min_obstacle = math.inf
        self._captured = np.zeros(vehicles, dtype=bool)
        self._all_captured = False
        self._max_alt_error = -math.inf
        self._max_tilt = -math.inf
        self._leader_target_m = math.nan
        self._trajectory: list[dict[str, Any]] = []
        self._next_trajectory_t = -math.inf
        self._last_pair = np.empty(0)
        self._last: _Sample | None = None
        self._leader: int | None = None
        self.events: list[dict[str, Any]] = []

    def note_event(self, event: dict[str, Any]) -> None:
        """Keep a change in the fleet (a vehicle lost or rejoined, a new leader) for the result."""
        self.events.append(event)

    def count_setpoints(self, n: int = 1) -> None:
        """Count ``n`` setpoints sent to vehicles."""
        self.setpoints_sent += n

    def count_telemetry(self, n: int = 1) -> None:
        """Count ``n`` telemetry messages (state samples) received."""
        self.telemetry_received += n

    def record(self, t_s: float, pos_m: np.ndarray, *, target_pos_m: np.ndarray, leader: int,
               active: np.ndarray | None = None, tilt_rad: np.ndarray | None = None,
               obstacle_pos_m: np.ndarray | None = None) -> None:
        """Add the fleet state at time ``t_s`` (s since the formation start).

        Args:
            t_s: sample time, s; non-decreasing.
            pos_m: positions (N, 3), fleet frame, m.
            target_pos_m: target position (3,), m.
            leader: leader index.
            active: (N,) bool, all active if None.
            tilt_rad: tilt of each vehicle (N,), rad, if known.
            obstacle_pos_m: obstacle positions (M, 3), m, if any.
        """
        pos = np.asarray(pos_m, dtype=float)
        if pos.shape != (self.vehicles, 3):
            raise ValueError(f"pos_m must be ({self.vehicles}, 3), got {pos.shape}")
        if self._times and t_s < self._times[-1]:
            raise ValueError(f"samples must come in time order: {t_s} after {self._times[-1]}")
        live = np.ones(self.vehicles, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        all_live = active is None or bool(live.all())
        any_live = all_live or bool(live.any())
        target = np.asarray(target_pos_m, dtype=float)

        # Every pair's distance in the order of (pair_i, pair_j) (pdist's condensed order), the bits of
        # sqrt(dx² + dy² + dz²) summed in that order: in C, not through (N², 3) temporaries (1000 vehicles:
        # 2.5 ms a tick instead of 40).
        pair = pdist(pos)
        if not all_live:
            pair[~(live[self._pair_i] & live[self._pair_j])] = np.nan
        self._append_pairs(pair)
        self._times.append(float(t_s))
        if pair.size and (all_live or not np.isnan(pair).all()):
            self._min_pair = min(self._min_pair, float(pair.min() if all_live else np.nanmin(pair)))

        obstacles = _EMPTY if obstacle_pos_m is None else np.asarray(obstacle_pos_m, dtype=float).reshape(-1, 3)
        if obstacles.shape[0] and any_live:
            gap = (pos if all_live else pos[live])[:, None, :] - obstacles[None, :, :]
            self._min_obstacle = min(self._min_obstacle, float(np.sqrt((gap * gap).sum(axis=2).min())))

        alt_error = np.abs(pos[:, 2] - self.z_d_m)
        if not self._all_captured:
            self._captured |= live & (alt_error <= self.altitude_capture_m)
            self._all_captured = bool(self._captured.all())
        if any_live and (self._all_captured or (self._captured | ~live).all()):
            self._max_alt_error = max(self._max_alt_error,
                                      float(alt_error.max() if all_live else alt_error[live].max()))
        if tilt_rad is not None and any_live:
            tilt = np.asarray(tilt_rad, dtype=float)
            self._max_tilt = max(self._max_tilt, float(tilt.max() if all_live else tilt[live].max()))
        self._leader = leader
        to_target = pos[leader] - target
        self._leader_target_m = math.sqrt(float(to_target @ to_target)) if live[leader] else math.nan

        self._last_pair = pair
        self._last = (float(t_s), pos.copy(), target.copy(), live.copy(), obstacles.copy())
        if t_s >= self._next_trajectory_t:
            self._trajectory.append(self._last)
            start = self._times[0]
            steps = math.floor((t_s - start) / self.trajectory_interval_s + 1e-9) + 1
            self._next_trajectory_t = start + steps * self.trajectory_interval_s

    def _append_pairs(self, pair: np.ndarray) -> None:
        block, row = divmod(len(self._times), HISTORY_BLOCK_ROWS)
        if block == len(self._pair_blocks):
            self._pair_blocks.append(np.empty((HISTORY_BLOCK_ROWS, self._pair_i.size), dtype=np.float32))
        self._pair_blocks[block][row] = pair

    def _pair_history(self, start: int = 0) -> Iterator[np.ndarray]:
        """Pair distances (samples, pairs) of the samples from ``start`` on, block by block (views)."""
        end = len(self._times)
        for first in range(start - start % HISTORY_BLOCK_ROWS, end, HISTORY_BLOCK_ROWS):
            block = self._pair_blocks[first // HISTORY_BLOCK_ROWS]
            yield block[max(start - first, 0):min(end - first, HISTORY_BLOCK_ROWS)]

    def _pair_row(self, index: int) -> np.ndarray:
        return self._pair_blocks[index // HISTORY_BLOCK_ROWS][index % HISTORY_BLOCK_ROWS]

    @property
    def min_pair_distance_m(self) -> float | None:
        """Closest distance between two active vehicles so far, m (None: no pair yet)."""
        return _json_float(self._min_pair)

    @property
    def min_obstacle_distance_m(self) -> float | None:
        """Closest distance between an active vehicle and an obstacle so far, m (None: none yet)."""
        return _json_float(self._min_obstacle)

    def steady_over(self, window_s: float) -> bool | None:
        """Whether the formation was **steady** (:mod:`gcs.record.definitions`) over the last
        ``window_s`` of samples (False until that much was recorded; None without pairs)."""
        if self._pair_i.size == 0 or not self._times:
            return None
        times = self._times
        if times[-1] - times[0] < window_s:
            return False
        start = bisect.bisect_left(times, times[-1] - window_s)
        first = self._pair_row(start)  # "steady" (definitions.steady): every sample within the band of the first
        return all(bool(within_band(block, first, self.settle_band_m).all()) for block in self._pair_history(start))

    def settled_time_s(self) -> float | None:
        """``formation_settled_time_s``, see the module docstring."""
        if not self._times or self._pair_i.size == 0:
            return None
        final = self._pair_row(len(self._times) - 1)
        within_final = np.concatenate([within_band(block, final, self.settle_band_m) for block in self._pair_history()])
        return settled_from(np.asarray(self._times), within_final, hold_s=self.settle_hold_s)

    def result(self) -> dict[str, Any]:
        """The metrics as a JSON-able dict."""
        if not self._times or self._last is None:
            raise ValueError("no samples recorded")
        samples = list(self._trajectory)
        if samples[-1] is not self._last:
            samples.append(self._last)
        return {
            "scenario": self.scenario,
            "sim_time_s": self._times[-1] - self._times[0],
            "vehicles": self.vehicles,
            "leader_target_distance_final_m": _json_float(self._leader_target_m),
            "min_pair_distance_m": _json_float(self._min_pair),
            "min_obstacle_distance_m": _json_float(self._min_obstacle),
            "pair_distance_final_m": {f"{i}-{j}": _json_float(float(d))
                                      for i, j, d in zip(self._pair_i, self._pair_j, self._last_pair)},
            "formation_settled_time_s": self.settled_time_s(),
            "settle_band_m": self.settle_band_m,
            "settle_hold_s": self.settle_hold_s,
            "max_altitude_error_m": _json_float(self._max_alt_error),
            "max_tilt_deg": _json_float(math.degrees(self._max_tilt)),
            "setpoints_sent": self.setpoints_sent,
            "telemetry_received": self.telemetry_received,
            "trajectory_interval_s": self.trajectory_interval_s,
            "trajectory": [_trajectory_entry(sample) for sample in samples],
            "leader_final": self._leader,
            "events": list(self.events),
        }
