"""The fleet sample of one formation tick, shared by ``gcs run`` and ``gcs replay``.

At tick k (formation time t = k/rate_hz) the sample takes every vehicle's latest state in the
fleet frame and decides which vehicles are active; :meth:`FormationSampler.record` then adds it
to the metrics (``gcs run`` does that after the tick's setpoints are out, off the path from a
position report to its answer). A vehicle is active while its position is younger than
``STALE_AFTER_S`` of formation time (counted in ticks since its last new LOCAL_POSITION_NED)
and it is armed in its external mode (OFFBOARD / GUIDED) and it is not lost (:mod:`gcs.flight.health`:
no heartbeat or position for the lost-vehicle timeout); the leader is the one
:class:`gcs.flight.health.FleetHealth` elects. The replay feeds recorded telemetry into the same
vehicles and calls the same sample at the same points of the packet stream, so it reproduces
the live metrics.

The live world (:mod:`gcs.environment.world`), when the sampler has one, gives each tick its
target and obstacles from the tracks heard so far, on the world's clock (the leader's vehicle
time; formation time 0 is ``world.clock_origin_s``): the sample carries them for the law, the
metrics and the displays, and each track's closest approach to the fleet is kept.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.environment.tracks import TrackView
from gcs.environment.world import LiveWorld
from gcs.flight.adapters.base import AutopilotAdapter
from gcs.formation.controller import Surroundings
from gcs.defaults import DEFAULT_LOST_AFTER_S
from gcs.flight.clocks import ClockEvent, ClockRates
from gcs.flight.health import STALE_AFTER_S, FleetHealth, HealthEvent
from gcs.record.metrics import MetricsRecorder
from gcs.scenarios.scenario import Scenario
from gcs.flight.fleet import Fleet
from protocol.dialect import mavlink



@dataclass(frozen=True)
class TickSample:
    """One tick's fleet state: formation time (s), positions (N, 3; fleet frame, m), which vehicles are active (N,), target (3,) and obstacle positions (M, 3), m,
    the leader's index, each vehicle's tilt (N,), rad (0 if not reported yet) and what changed
    in the fleet's health at this tick; with a live world, the tick's target and obstacles for
    the law, the tracks as displayed and whether the live target is lost."""

    t_s: float
    pos_m: np.ndarray
    active: np.ndarray
    target_m: np.ndarray
    obstacles_m: np.ndarray
    leader: int
    tilt_rad: np.ndarray
    events: tuple[HealthEvent, ...] = ()
    surroundings: Surroundings | None = None
    tracks: tuple[TrackView, ...] = ()
    target_lost: bool = False


class FormationSampler:
    """Samples the fleet at each formation tick into a :class:`MetricsRecorder`.

    Create it when the formation starts (it counts position reports from then on).

    Args:
        scenario: the flight (leader, target and obstacle models).
        fleet: the vehicles, in scenario order.
        adapters: their autopilot adapters (who is in the external mode).
        recorder: receives one sample per tick.
        rate_hz: formation tick rate, Hz of vehicle time.
        lost_after_s: a vehicle silent this long (fleet time) is lost, see :mod:`gcs.flight.health`.
        world: the live world the target and obstacles come from (None: the scenario's models).
    """

    def __init__(self, scenario: Scenario, fleet: Fleet, adapters: Sequence[AutopilotAdapter],
                 recorder: MetricsRecorder, *, rate_hz: float, lost_after_s: float = DEFAULT_LOST_AFTER_S,
                 world: LiveWorld | None = None) -> None:
        self.scenario = scenario
        self.world = world
        self.fleet = fleet
        self.adapters = list(adapters)
        self.recorder = recorder
        self.dt_s = 1.0 / rate_hz
        self._stale_ticks = max(1, math.ceil(STALE_AFTER_S * rate_hz))
        n = len(fleet)
        self._updates = np.array([v.position_updates for v in fleet], dtype=np.int64)
        self._fresh_at = np.zeros(n, dtype=np.int64)
        # Each adapter's in_external_mode, for the fleet at once: the custom_mode of its external mode.
        self._external_modes = np.array([a.custom_mode_of(a.external_mode) for a in self.adapters], dtype=np.int64)
        self.health = FleetHealth(list(fleet), leader=scenario.leader, lost_after_s=lost_after_s,
                                  eligible=self._flying)
        self.health.start()
        self.clocks = ClockRates([v.system_id for v in fleet], period_s=self.dt_s)

    def _flying(self, i: int) -> bool:
        """Vehicle i flies under the ground station: armed in its external mode, not released."""
        vehicle = self.fleet[i]
        return vehicle.armed and self.adapters[i].in_external_mode and vehicle.released is None

    def sample(self, k: int) -> TickSample:
        """Sample tick ``k`` from the vehicles' latest state (health events go to the recorder now)."""
        t = k * self.dt_s
        self.fleet.take_telemetry()  # every report received before the sample counts, as in a replay
        pos, _ = self.fleet.state()
        recorder = self.recorder
        health = self.health
        events = health.update(t)
        for event in events:
            recorder.note_event(event.as_dict())
        # The fleet's state in a few arrays, not a loop of calls per vehicle: this runs every tick.
        vehicles = self.fleet.vehicles
        updates = np.array([v.position_updates for v in vehicles], dtype=np.int64)
        fresh = updates != self._updates
        if fresh.any():
            recorder.count_telemetry(int((updates - self._updates).sum()))
            self._fresh_at[fresh] = k
            self._updates = updates
        base_mode = np.array([v.base_mode for v in vehicles], dtype=np.int64)
        custom_mode = np.array([v.custom_mode for v in vehicles], dtype=np.int64)
        external = ((base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) != 0) & (custom_mode == self._external_modes)
        active = (k - self._fresh_at < self._stale_ticks) & external & ~health.lost
        tilt = np.array([0.0 if v.tilt_rad is None else v.tilt_rad for v in vehicles])
        scenario, world = self.scenario, self.world
        if world is None:
            return TickSample(t_s=t, pos_m=pos, active=active, target_m=scenario.target.position_m(t),
                              obstacles_m=scenario.obstacles.position_m(t), leader=health.leader,
                              tilt_rad=tilt, events=tuple(events))
        t_world = world.clock_origin_s + t
        around = world.surroundings(t_world, pos[health.leader])
        world.note_fleet(t_world, pos, active)
        return TickSample(t_s=t, pos_m=pos, active=active, target_m=around.target_pos_m,
                          obstacles_m=around.obstacle_pos_m, leader=health.leader, tilt_rad=tilt,
                          events=tuple(events), surroundings=around, tracks=world.views(t_world),
                          target_lost=world.target_lost)

    def record(self, sample: TickSample) -> ClockEvent | None:
        """Add a sample to the metrics, and the fleet's clocks to their judge (:mod:`gcs.flight.clocks`).

        Call it right after :meth:`sample`, with no wait between (the clocks are read from the
        vehicles as they are now): ``gcs run`` does so once the tick's setpoints are out, since
        judging the clocks takes milliseconds once a second. Returns the clocks' event, if any
        (also noted in the metrics).
        """
        self.recorder.record(sample.t_s, sample.pos_m, target_pos_m=sample.target_m, leader=sample.leader,
                             active=sample.active, tilt_rad=sample.tilt_rad, obstacle_pos_m=sample.obstacles_m)
        health = self.health
        event = self.clocks.note(sample.t_s, health.position_times_s(), health.position_arrivals_s())
        if event is not None:
            self.recorder.note_event(event.as_dict())
        return event
