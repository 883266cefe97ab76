"""Offline run of a scenario: the formation law and the vehicles in one process, no MAVLink.

Each control tick (20 Hz by default, the period the MAVLink ground station uses) evaluates
the law (13)/(24) on the measured fleet state, steps the reference point masses
(:mod:`gcs.formation.reference`) and hands the setpoints to the plant, as fast as the CPU allows:

* ``point-mass``: the plant is the reference itself, model (1) exactly;
* ``quadrotor``: :class:`sitl_sim.sim.QuadrotorFleet`, the model (32)-(35) under the
  backstepping loops (36)-(43), tracking the setpoints with feed-forward, or (``setpoints``
  "position", the paper's form) their positions alone, as a MAVLink vehicle sent position-only
  setpoints does: the loops (37)-(38) then regulate to each position with zero desired velocity.

The metrics add what the form changes, over the last :data:`SETPOINT_LAG_WINDOW_S` of the run:
``leader_setpoint_lag_m``, the leader's mean lag behind its setpoints, and ``leader_setpoint_speed_mps``,
their mean speed (:mod:`gcs.record.setpoint_lag` defines both).

Start state: planar (swarm) scenarios start with every vehicle hovering at (x0, y0, z_d),
which is what a MAVLink flight looks like once the vehicles have taken off and the
formation starts; a 3-D scenario (case 1) starts at rest at its initial positions. The
formation starts at t = 0, the time origin of the target and obstacle models.

A scenario with a live target or traffic (:mod:`gcs.scenarios.live`) flies its scripted senders
through the ground station's own track filter and table (:class:`gcs.offline.live_feed.OfflineFeed`):
the target and obstacles of each tick are the tracks' estimates, reports sampled at each sender's
rate with its silences, so the offline run sees what ``gcs run`` hears; ``metrics["live"]`` has
the same figures.

Progress goes to the ``on_progress`` callback; the command line (:mod:`gcs.cli.simulate`)
draws it as a progress bar and prints the metrics.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gcs.defaults import (DEFAULT_MODEL, DEFAULT_RATE_HZ, DEFAULT_SETPOINT_FORM, MODELS, SETPOINT_FORMS, Model,
                          SetpointForm)
from gcs.offline.live_feed import OfflineFeed, is_live
from gcs.formation.controller import FormationController
from gcs.record.metrics import MetricsRecorder, scenario_fields
from gcs.record.setpoint_lag import setpoint_lag
from gcs.record.verdict import judge
from gcs.formation.reference import Setpoints
from gcs.scenarios.scenario import Scenario
from sitl_sim.defaults import DEFAULT_PHYSICS_HZ

PROGRESS_INTERVAL_S = 1.0  # of sim time between progress reports
# The leader's setpoint lag is averaged over this much of the end of a run, s: long enough for many
# periods of the vehicle's loops, late enough for a moving target's run to be in its steady state.
SETPOINT_LAG_WINDOW_S = 100.0


class SimulationError(RuntimeError):
    """An offline run cannot be set up (bad settings, missing vehicle model)."""


class _Plant(Protocol):
    pos_m: np.ndarray
    vel_mps: np.ndarray
    tilt_rad: np.ndarray | None

    def track(self, setpoints: Setpoints, dt_s: float, *, form: SetpointForm) -> None: ...


class _PointMassPlant:
    """Model (1): the vehicle is exactly where its reference is, whatever the setpoints' form."""

    def __init__(self, pos_m: np.ndarray) -> None:
        self.pos_m = np.array(pos_m, dtype=float)
        self.vel_mps = np.zeros_like(self.pos_m)
        self.tilt_rad: np.ndarray | None = None

    def track(self, setpoints: Setpoints, dt_s: float, *, form: SetpointForm) -> None:
        self.pos_m = setpoints.pos_m
        self.vel_mps = setpoints.vel_mps


class _QuadrotorPlant:
    """The lead's quadrotor fleet, tracking position, velocity and acceleration setpoints (form
    "full"), or positions alone (form "position": zero desired velocity and acceleration)."""

    def __init__(self, pos_m: np.ndarray, physics_hz: float) -> None:
        try:
            from sitl_sim.control import Reference
            from sitl_sim.sim import QuadrotorFleet, hover_state
        except ImportError as exc:
            raise SimulationError(f"model 'quadrotor' needs sitl_sim.sim: {exc}") from None
        self._reference = Reference
        try:
            self._fleet = QuadrotorFleet(hover_state(pos_m), physics_hz=physics_hz)
        except ValueError as exc:
            raise SimulationError(str(exc)) from None

    @property
    def pos_m(self) -> np.ndarray:
        return self._fleet.pos_m

    @property
    def vel_mps(self) -> np.ndarray:
        return self._fleet.vel_mps

    @property
    def tilt_rad(self) -> np.ndarray:
        return self._fleet.tilt_rad

    def track(self, setpoints: Setpoints, dt_s: float, *, form: SetpointForm) -> None:
        if form == "position":
            self._fleet.reference = self._reference(pos_m=setpoints.pos_m)
        else:
            self._fleet.reference = self._reference(pos_m=setpoints.pos_m, vel_mps=setpoints.vel_mps,
                                                    acc_mps2=setpoints.acc_mps2)
        self._fleet.advance(dt_s)


@dataclass(frozen=True, kw_only=True)
class SimulationResult:
    """Metrics (JSON-able, see :mod:`gcs.record.metrics`) and the wall-clock time of the run."""

    metrics: dict[str, Any]
    wall_time_s: float


def position_loop_gains() -> tuple[float, float]:
    """(1 + λ3λ4, λ3 + λ4) of the quadrotor model's x loop, eq. (37), in 1/s² and 1/s (the y loop (38)
    has λ5, λ6; :mod:`sitl_sim.control` says why all four default to 1).

    Raises:
        SimulationError: sitl_sim's controller cannot be imported.
    """
    try:
        from sitl_sim.control import DEFAULT_GAINS
    except ImportError as exc:
        raise SimulationError(f"the quadrotor's gains need sitl_sim.control: {exc}") from None
    return DEFAULT_GAINS.loop(1)


def start_positions_m(scenario: Scenario) -> np.ndarray:
    """Where the offline run starts: (x0, y0, z_d) if planar, else the initial positions."""
    pos = np.array(scenario.initial_positions_m, dtype=float)
    if scenario.planar:
        pos[:, 2] = scenario.z_d_m
    return pos


def simulate(scenario: Scenario, *, duration_s: float | None = None, model: Model = DEFAULT_MODEL,
             rate_hz: float = DEFAULT_RATE_HZ, physics_hz: float = DEFAULT_PHYSICS_HZ,
             setpoints: SetpointForm = DEFAULT_SETPOINT_FORM,
             on_progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Fly ``scenario`` offline for ``duration_s`` (default: the scenario's) at ``rate_hz``.

    ``physics_hz`` is the quadrotor model's step rate (``sitl-fleet``'s default, 400 Hz);
    ``setpoints`` the form the vehicles are given, "full" or "position" (the module docstring says
    what each does); ``on_progress(t_s)`` is called about every ``PROGRESS_INTERVAL_S`` of sim time.

    Raises:
        SimulationError: a non-positive duration or rate, an unknown model or setpoint form, or a
            physics rate too slow for the backstepping gains.
    """
    duration = scenario.duration_s if duration_s is None else duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise SimulationError(f"rate must be a positive number of hertz, got {rate_hz!r}")
    if model not in MODELS:
        raise SimulationError(f"unknown model {model!r}; choose {' or '.join(MODELS)}")
    if setpoints not in SETPOINT_FORMS:
        raise SimulationError(f"unknown setpoint form {setpoints!r}; choose {' or '.join(SETPOINT_FORMS)}")

    start = start_positions_m(scenario)
    plant: _Plant = _PointMassPlant(start) if model == "point-mass" else _QuadrotorPlant(start, physics_hz)
    n = scenario.vehicle_count
    active = np.ones(n, dtype=bool)  # no vehicle is ever lost offline
    controller = FormationController(scenario, rate_hz=rate_hz)
    controller.start(0.0, plant.pos_m, plant.vel_mps)
    recorder = MetricsRecorder(scenario=scenario.name, vehicles=n, z_d_m=scenario.z_d_m)
    dt = controller.dt_s
    ticks = max(1, round(duration * rate_hz))
    progress_every = max(1, round(PROGRESS_INTERVAL_S * rate_hz))
    leader = scenario.leader
    # The leader's setpoint of each tick, and where it was at the end of that tick.
    leader_setpoints_m, leader_positions_m = np.zeros((ticks, 3)), np.zeros((ticks, 3))
    feed = OfflineFeed(scenario) if is_live(scenario) else None

    wall_start = time.perf_counter()
    for k in range(ticks + 1):
        t = k * dt
        pos = np.array(plant.pos_m)
        if k:
            leader_positions_m[k - 1] = pos[leader]
        recorder.count_telemetry(n)
        around = feed.surroundings(t, pos[leader]) if feed is not None else None
        if around is None:
            recorder.record(t, pos, target_pos_m=controller.target_pos_m(t), leader=scenario.leader,
                            tilt_rad=plant.tilt_rad, obstacle_pos_m=controller.obstacle_pos_m(t))
        else:
            recorder.record(t, pos, target_pos_m=around.target_pos_m, leader=scenario.leader,
                            tilt_rad=plant.tilt_rad, obstacle_pos_m=around.obstacle_pos_m)
            feed.world.note_fleet(t, pos, active)
        if on_progress is not None and k % progress_every == 0:
            on_progress(t)
        if k == ticks:
            break
        sent = controller.tick(t, pos, active, surroundings=around)
        leader_setpoints_m[k] = sent.pos_m[leader]
        recorder.count_setpoints(n)
        plant.track(sent, dt, form=setpoints)
    wall = time.perf_counter() - wall_start

    metrics = recorder.result()
    lag = setpoint_lag(leader_setpoints_m, leader_positions_m, tick_s=dt, window_s=SETPOINT_LAG_WINDOW_S)
    metrics.update(model=model, rate_hz=rate_hz, planned_time_s=ticks * dt, setpoints=setpoints,
                   leader_setpoint_lag_m=lag.lag_m if lag is not None else None,
                   leader_setpoint_speed_mps=lag.speed_mps if lag is not None else None, **scenario_fields(scenario))
    if feed is not None:
        metrics["live"] = feed.world.summary(ticks * dt)
    metrics["verdict"] = judge(metrics)
    return SimulationResult(metrics=metrics, wall_time_s=wall)
