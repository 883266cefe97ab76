"""From formation force to vehicle setpoint: a reference point mass per vehicle. No I/O.

Design (deliberate). The paper's Fig. 7 feeds the potential-field force u through the point
mass model (1), ṗ = v, v̇ = u/m, and the backstepping position loop tracks the resulting
desired trajectory. The ground station does the same: it keeps, per vehicle, a reference
point mass (p_ref, v_ref), initialised at the vehicle's measured position and velocity when
the formation starts. Each control tick of period dt it

1. evaluates the law on the *measured* positions (so neighbours react to where vehicles
   really are, not to where their references are) and on the *reference* velocities v_ref
   (the damping terms act on the velocities the vehicles are flying to, not on the
   autopilots' estimates of them: see "Velocities" below),
2. sets a_ref = u/m and integrates the reference exactly over dt with constant
   acceleration: p_ref += v_ref dt + ½ a_ref dt², v_ref += a_ref dt,
3. sends (p_ref, v_ref, a_ref): position, velocity and acceleration feed-forward, the state
   the vehicle should have at the end of the tick. A vehicle that tracks perfectly therefore
   follows model (1) exactly.

Leash: if ‖p_ref − p_meas‖ exceeds ``leash_m`` the reference is put back on the sphere of
that radius around the vehicle and loses the velocity component pointing further out, like
a mass on a rope. A vehicle that cannot follow (saturated, blocked, slow to take off) thus
does not wind up a runaway reference. In planar mode the leash is measured horizontally, so
a vehicle still climbing to z_d is not held back.

Feed-forward bound: the acceleration sent is a_ref scaled down to at most
``max_feedforward_mps2`` (2 g) in norm; the reference itself still integrates the full u/m.
Near an obstacle or a neighbour the repulsion can ask for far more than a quadrotor tilted
to 35° can give (g·tan 35° ≈ 6.9 m/s²), and an autopilot refuses a setpoint with an absurd
acceleration as a whole (ours above 50 m/s²), position and velocity included, just when the
vehicle most needs to move away.

Velocities: the law's damping terms integrate any error in the velocity they are given, so
the formation's path is very sensitive to it: offline, a slowly wandering error of 0.1 m/s
(15 s correlation) in the velocities the law sees moves the three-robot swarm 5-15 m off its
path within 300 s, where a 0.3 m wandering error in the positions moves it 0.4-4 m. Real
PX4 SIH reports a velocity that differs from the derivative of its own position by 0.29 m/s
(median; ArduCopter SITL: 0.02 m/s), and its position controller tracks p_ref in position,
so feeding the law its velocity estimate drove three PX4 5.7-10.1 m off the offline path in
300 s, three ArduCopter 2.0-2.9 m; on the reference velocities 1.2-1.8 m and 0.07-0.14 m
(``python -m benchmarks.peer_formation --px4 3`` / ``--arducopter 3 --duration 300``; seven
ArduCopter over 1000 s: within 1.5 m). The reference velocity is what a vehicle
that tracks its setpoints flies; offline (quadrotor model) the two differ by a few cm/s and
the runs by under 0.1 m.

Planar mode holds p_ref_z = z_d and v_ref_z = a_ref_z = 0 (the swarm cases fly in the
plane z = z_d). Inactive vehicles are held: their reference stays where it is, at rest.

Speed: the tick is one numba-compiled loop over the vehicles (a dozen numpy calls of a few
µs each would cost more than the formation law itself).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from gcs.formation.potential import DEFAULT_MASS_KG

DEFAULT_LEASH_M = 5.0
DEFAULT_MAX_FEEDFORWARD_MPS2 = 2.0 * 9.80665
DEFAULT_Z_D_M = 10.0


@dataclass(frozen=True, kw_only=True)
class ReferenceConfig:
    """Settings of the reference point masses.

    Attributes:
        mass_kg: m of model (1), kg.
        leash_m: largest allowed ‖p_ref − p_meas‖, m.
        planar: keep the references in the plane z = z_d_m.
        z_d_m: flight altitude of planar mode, m.
        max_feedforward_mps2: largest norm of the acceleration sent, m/s².
    """

    mass_kg: float = DEFAULT_MASS_KG
    leash_m: float = DEFAULT_LEASH_M
    planar: bool = False
    z_d_m: float = DEFAULT_Z_D_M
    max_feedforward_mps2: float = DEFAULT_MAX_FEEDFORWARD_MPS2

    def __post_init__(self) -> None:
        for name in ("mass_kg", "leash_m", "max_feedforward_mps2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ReferenceConfig.{name} must be a positive finite number, got {value!r}")
        if not math.isfinite(self.z_d_m):
            raise ValueError(f"ReferenceConfig.z_d_m must be finite, got {self.z_d_m!r}")


DEFAULT_REFERENCE = ReferenceConfig()


@dataclass(frozen=True, kw_only=True, eq=False)
class Setpoints:
    """What each vehicle is asked to track, (N, 3) arrays in the fleet frame (ENU)."""

    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray


class ReferenceIntegrator:
    """The reference point masses of N vehicles, stepped once per control tick."""

    def __init__(self, config: ReferenceConfig = DEFAULT_REFERENCE) -> None:
        self.config = config
        self._pos = np.zeros((0, 3))
        self._vel = np.zeros((0, 3))

    @property
    def pos_m(self) -> np.ndarray:
        """p_ref (N, 3), m (a copy)."""
        return self._pos.copy()

    @property
    def vel_mps(self) -> np.ndarray:
        """v_ref (N, 3), m/s (a copy)."""
        return self._vel.copy()

    def reset(self, pos_m: np.ndarray, vel_mps: np.ndarray) -> None:
        """Start every reference at the measured state (N, 3), m and m/s."""
        pos = np.array(pos_m, dtype=float)
        vel = np.array(vel_mps, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3 or vel.shape != pos.shape:
            raise ValueError(f"pos_m and vel_mps must be (N, 3), got {pos.shape} and {vel.shape}")
        if self.config.planar:
            pos[:, 2] = self.config.z_d_m
            vel[:, 2] = 0.0
        self._pos, self._vel = pos, vel

    def step(self, force_n: np.ndarray, pos_meas_m: np.ndarray, dt_s: float, *,
             active: np.ndarray | None = None) -> Setpoints:
        """Advance every reference by ``dt_s`` under ``force_n`` (N, 3), N.

        Args:
            force_n: formation forces u (N, 3) from the measured state, N.
            pos_meas_m: measured positions (N, 3), m, for the leash.
            dt_s: control period, s.
            active: (N,) bool; inactive references are held at rest. All active if None.

        Returns:
            The setpoints (p_ref, v_ref, a_ref) at the end of the tick.
        """
        n = self._pos.shape[0]
        force = np.asarray(force_n, dtype=float)
        meas = np.asarray(pos_meas_m, dtype=float)
        if force.shape != (n, 3) or meas.shape != (n, 3):
            raise ValueError(f"force_n and pos_meas_m must be ({n}, 3) like the reset state, "
                             f"got {force.shape} and {meas.shape}")
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be positive, got {dt_s!r}")
        live = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if live.shape != (n,):
            raise ValueError(f"active must be ({n},), got {live.shape}")
        acc = np.empty((n, 3))
        cfg = self.config
        _step(self._pos, self._vel, np.ascontiguousarray(force), np.ascontiguousarray(meas), live, cfg.mass_kg,
              float(dt_s), cfg.planar, cfg.z_d_m, cfg.leash_m, cfg.max_feedforward_mps2, acc)
        return Setpoints(pos_m=self._pos.copy(), vel_mps=self._vel.copy(), acc_mps2=acc)


@njit(cache=True)
def _step(pos, vel, force, meas, live, mass, dt, planar, z_d, leash, max_acc, acc) -> None:
    """The tick of :meth:`ReferenceIntegrator.step` in place on ``pos``, ``vel``; fills ``acc``.

    Per vehicle: a_ref = u/m (0 if inactive, and z in planar mode), the exact constant-
    acceleration update, then the leash; ``acc`` gets a_ref bounded to ``max_acc`` in norm
    (see the module docstring).
    """
    half = 0.5 * dt
    leash2 = leash ** 2
    for i in range(pos.shape[0]):
        if not live[i]:
            vel[i, 0] = vel[i, 1] = vel[i, 2] = 0.0
        for k in range(3):
            acc[i, k] = 0.0 if not live[i] or (planar and k == 2) else force[i, k] / mass
            pos[i, k] += (vel[i, k] + half * acc[i, k]) * dt
            vel[i, k] += acc[i, k] * dt
        ox, oy = pos[i, 0] - meas[i, 0], pos[i, 1] - meas[i, 1]
        oz = 0.0 if planar else pos[i, 2] - meas[i, 2]
        d2 = ox * ox + oy * oy + oz * oz
        if live[i] and d2 > leash2:
            r = math.sqrt(d2)
            ux, uy, uz = ox / r, oy / r, oz / r
            pos[i, 0] = meas[i, 0] + leash * ux
            pos[i, 1] = meas[i, 1] + leash * uy
            pos[i, 2] = z_d if planar else meas[i, 2] + leash * uz
            outward = max(vel[i, 0] * ux + vel[i, 1] * uy + vel[i, 2] * uz, 0.0)
            vel[i, 0] -= outward * ux
            vel[i, 1] -= outward * uy
            vel[i, 2] -= outward * uz
        norm = math.sqrt(acc[i, 0] ** 2 + acc[i, 1] ** 2 + acc[i, 2] ** 2)
        if norm > max_acc:
            scale = max_acc / norm
            acc[i, 0] *= scale
            acc[i, 1] *= scale
            acc[i, 2] *= scale
