"""The fleet sample of one formation tick, shared by ``gcs run`` and ``gcs replay``.

At tick k (formation time t = k/rate_hz) the sample takes every vehicle's latest state in the
fleet frame, decides which vehicles are active and records the metrics sample. A vehicle is
active while its position is younger than ``STALE_AFTER_S`` of formation time (counted in
ticks since its last new LOCAL_POSITION_NED) and it is armed in its external mode (OFFBOARD /
GUIDED). The replay feeds recorded telemetry into the same vehicles and calls the same
sample at the same points of the packet stream, so it reproduces the live metrics.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.adapters import AutopilotAdapter
from gcs.metrics import MetricsRecorder
from gcs.scenario import Scenario
from gcs.vehicles import Fleet

STALE_AFTER_S = 1.0


@dataclass(frozen=True)
class TickSample:
    """One tick's fleet state: formation time (s), positions and velocities (N, 3; fleet frame,
    m and m/s), which vehicles are active (N,), target (3,) and obstacle positions (M, 3), m."""

    t_s: float
    pos_m: np.ndarray
    vel_mps: np.ndarray
    active: np.ndarray
    target_m: np.ndarray
    obstacles_m: np.ndarray


class FormationSampler:
    """Samples the fleet at each formation tick into a :class:`MetricsRecorder`.

    Create it when the formation starts (it counts position reports from then on).

    Args:
        scenario: the flight (leader, target and obstacle models).
        fleet: the vehicles, in scenario order.
        adapters: their autopilot adapters (who is in the external mode).
        recorder: receives one sample per tick.
        rate_hz: formation tick rate, Hz of vehicle time.
    """

    def __init__(self, scenario: Scenario, fleet: Fleet, adapters: Sequence[AutopilotAdapter],
                 recorder: MetricsRecorder, *, rate_hz: float) -> None:
        self.scenario = scenario
        self.fleet = fleet
        self.adapters = list(adapters)
        self.recorder = recorder
        self.dt_s = 1.0 / rate_hz
        self._stale_ticks = max(1, math.ceil(STALE_AFTER_S * rate_hz))
        self._updates = [v.position_updates for v in fleet]
        n = len(fleet)
        self._fresh_at = [0] * n
        self._active = np.ones(n, dtype=bool)
        self._tilt = np.zeros(n)

    def sample(self, k: int) -> TickSample:
        """Sample tick ``k`` from the vehicles' latest state and record it."""
        t = k * self.dt_s
        pos, vel = self.fleet.state()
        recorder = self.recorder
        active, tilt, updates, fresh_at = self._active, self._tilt, self._updates, self._fresh_at
        for i, (vehicle, adapter) in enumerate(zip(self.fleet, self.adapters)):
            if vehicle.position_updates != updates[i]:
                recorder.count_telemetry(vehicle.position_updates - updates[i])
                updates[i] = vehicle.position_updates
                fresh_at[i] = k
            active[i] = k - fresh_at[i] < self._stale_ticks and vehicle.armed and adapter.in_external_mode
            tilt[i] = vehicle.tilt_rad if vehicle.tilt_rad is not None else 0.0
        target = self.scenario.target.position_m(t)
        obstacles = self.scenario.obstacles.position_m(t)
        recorder.record(t, pos, target_pos_m=target, leader=self.scenario.leader, active=active, tilt_rad=tilt,
                        obstacle_pos_m=obstacles)
        return TickSample(t_s=t, pos_m=pos, vel_mps=vel, active=active.copy(), target_m=target,
                          obstacles_m=obstacles)
