"""One formation tick, shared by the offline run and the MAVLink ground station. Pure numpy.

Each tick of period 1/rate_hz evaluates the law (13)/(24) on the *measured* positions and the
reference velocities (:mod:`gcs.formation.reference` says why), with the target and obstacle
models at the formation time t, and steps the reference point masses, which give the
setpoints (p_ref, v_ref, a_ref) every vehicle should reach at the end of the tick. Formation
time is the caller's clock minus the ``t0_s`` given to :meth:`FormationController.start`, so
t = 0 when the formation starts (the time origin of the target and obstacle models).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gcs.defaults import DEFAULT_RATE_HZ
from gcs.formation.law import formation_forces
from gcs.formation.potential import FieldParams
from gcs.formation.reference import ReferenceConfig, ReferenceIntegrator, Setpoints
from gcs.formation.targets import Obstacles, TargetModel


class FormationSpec(Protocol):
    """What a tick needs of a formation: :class:`gcs.scenarios.scenario.Scenario` is one.

    The law's layer reads a scenario through this shape so that it imports nothing above it.
    """

    @property
    def name(self) -> str: ...
    @property
    def vehicle_count(self) -> int: ...
    @property
    def leader(self) -> int: ...
    @property
    def field(self) -> FieldParams: ...
    @property
    def planar(self) -> bool: ...
    @property
    def z_d_m(self) -> float: ...
    @property
    def target(self) -> TargetModel: ...
    @property
    def obstacles(self) -> Obstacles: ...
    @property
    def initial_positions_m(self) -> np.ndarray: ...


@dataclass(frozen=True, kw_only=True, eq=False)
class Surroundings:
    """The target and the obstacles one tick sees, fleet frame (ENU, m, m/s): the scenario's models
    at t (:func:`scripted_surroundings`) or what the links report (:mod:`gcs.environment.world`).

    Attributes:
        target_pos_m, target_vel_mps: p_t and v_t (3,) of eq. (6)-(9).
        obstacle_pos_m, obstacle_vel_mps: p_o and v_o (M, 3) of eq. (10)-(12), (19)-(21); M may change per tick.
        obstacle_radius_m: each obstacle's r^β (M,), m; None: the field's for all.
    """

    target_pos_m: np.ndarray
    target_vel_mps: np.ndarray
    obstacle_pos_m: np.ndarray
    obstacle_vel_mps: np.ndarray
    obstacle_radius_m: np.ndarray | None = None


def scripted_surroundings(scenario: FormationSpec, t_s: float) -> Surroundings:
    """The scenario's target and obstacle models at formation time ``t_s``."""
    obstacles = scenario.obstacles
    return Surroundings(target_pos_m=scenario.target.position_m(t_s), target_vel_mps=scenario.target.velocity_mps(t_s),
                        obstacle_pos_m=obstacles.position_m(t_s), obstacle_vel_mps=obstacles.velocity_mps(t_s))


class ControllerNotStarted(RuntimeError):
    """:meth:`FormationController.tick` was called before :meth:`FormationController.start`."""


class FormationController:
    """The potential-field formation of one scenario, ticked at a fixed rate.

    Args:
        scenario: the flight (leader, field constants, target, obstacles, planar, z_d).
        rate_hz: control rate; every :meth:`tick` advances the references by 1/rate_hz s.
    """

    def __init__(self, scenario: FormationSpec, *, rate_hz: float = DEFAULT_RATE_HZ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number of hertz, got {rate_hz!r}")
        self.scenario = scenario
        self.rate_hz = rate_hz
        self.dt_s = 1.0 / rate_hz
        self.reference = ReferenceIntegrator(ReferenceConfig(mass_kg=scenario.field.mass_kg,
                                                             planar=scenario.planar, z_d_m=scenario.z_d_m))
        self._t0_s: float | None = None

    @property
    def started(self) -> bool:
        return self._t0_s is not None

    def formation_time_s(self, t_s: float) -> float:
        """Formation time t (s since the start) of the caller's clock reading ``t_s``."""
        if self._t0_s is None:
            raise ControllerNotStarted("FormationController.start() must be called before ticking")
        return t_s - self._t0_s

    def target_pos_m(self, t_s: float) -> np.ndarray:
        """Target position (3,) at clock reading ``t_s``, fleet frame, m."""
        return self.scenario.target.position_m(self.formation_time_s(t_s))

    def obstacle_pos_m(self, t_s: float) -> np.ndarray:
        """Obstacle positions (M, 3) at clock reading ``t_s``, fleet frame, m."""
        return self.scenario.obstacles.position_m(self.formation_time_s(t_s))

    def start(self, t0_s: float, pos_m: np.ndarray, vel_mps: np.ndarray) -> None:
        """Start the formation at clock reading ``t0_s`` from the measured state (N, 3), m and m/s."""
        pos = np.asarray(pos_m, dtype=float)
        if pos.shape != (self.scenario.vehicle_count, 3):
            raise ValueError(f"pos_m must be ({self.scenario.vehicle_count}, 3) for scenario "
                             f"{self.scenario.name!r}, got {pos.shape}")
        self.reference.reset(pos, vel_mps)
        self._t0_s = float(t0_s)

    def tick(self, t_s: float, pos_m: np.ndarray, active: np.ndarray, *, leader: int | None = None,
             surroundings: Surroundings | None = None) -> Setpoints:
        """One control period from the measured positions at clock reading ``t_s``.

        Args:
            t_s: clock reading of this tick, s (formation time t = t_s − t0_s).
            pos_m: measured positions (N, 3), fleet frame, m. The law's velocities are the
                references' (v_ref, what each vehicle is flying to), not the vehicles' estimates.
            active: (N,) bool; inactive vehicles get no force and their references are held.
            leader: index of the leader at this tick (default the scenario's; a new one after a failover).
            surroundings: the target and obstacles of this tick (default: the scenario's models at t).

        Returns:
            The setpoints (N, 3 each, fleet frame) for the end of the tick.
        """
        t = self.formation_time_s(t_s)
        scenario = self.scenario
        world = scripted_surroundings(scenario, t) if surroundings is None else surroundings
        force = formation_forces(pos_m, self.reference.vel_mps, leader=scenario.leader if leader is None else leader,
                                 active=active, target_pos_m=world.target_pos_m, target_vel_mps=world.target_vel_mps,
                                 obstacle_pos_m=world.obstacle_pos_m, obstacle_vel_mps=world.obstacle_vel_mps,
                                 obstacle_radius_m=world.obstacle_radius_m, params=scenario.field,
                                 planar=scenario.planar)
        return self.reference.step(force, pos_m, self.dt_s, active=active)


def warm_up(scenario: FormationSpec, *, rate_hz: float = DEFAULT_RATE_HZ) -> None:
    """Run one tick of the law and the references from the scenario's start positions, and forget it.

    The first call of each numba kernel compiles it, or loads it from numba's cache: seconds on a
    fresh install. That must not fall inside a flight, where a vehicle's setpoint timeout is a
    second of vehicle time (PX4 COM_OF_LOSS_T), a fraction of that in wall time on a sped-up
    fleet: on a fresh clone the first ``gcs demo`` lost every vehicle to its offboard failsafe.
    """
    controller = FormationController(scenario, rate_hz=rate_hz)
    pos = np.array(scenario.initial_positions_m, dtype=float)  # writable, as a flight's: numba compiles per layout
    rest = np.zeros_like(pos)
    controller.start(0.0, pos, rest)
    controller.tick(0.0, pos, np.ones(len(pos), dtype=bool))
