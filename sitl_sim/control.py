"""Backstepping altitude, position and attitude loops, eq. (36)-(43), for N vehicles.

Pure numpy. Each loop closes as e'' + (λa+λb)e' + (1+λaλb)e = 0. The paper gives no λ;
the defaults (ERRATA.md) are:

* altitude λ1 = λ2 = 2: poles −2 ± j, ζ = 0.89;
* x, y λ3..λ6 = 1: poles −1 ± j, ζ = 0.71, ω_n = 1.41 rad/s;
* roll, pitch λ7..λ10 = 12: poles −12 ± j, ζ ≈ 1, 8.5× faster than the position loop,
  which a cascade needs;
* yaw λ11 = λ12 = 6: poles −6 ± j.

Extension beyond the paper: a setpoint may carry a velocity and an acceleration. The
position loops then track (x − x_d, ẋ − ẋ_d) and feed ẍ_d forward, so a moving reference is
followed without the steady lag (λ3+λ4)v/(1+λ3λ4) of the paper's set-point regulator.
With zero velocity and acceleration this is exactly eq. (36)-(38). An axis whose position is
not given (``track_pos`` False) tracks velocity alone, as a velocity setpoint asks.

Guards: the wanted horizontal thrust direction (U_x, U_y) of (37)-(38) is limited in norm to
sin(tilt limit), so the desired attitude of (39)-(40) never tilts more than the limit and
the arcsin arguments stay in [−1, 1]; cos φ cos θ in (36) is bounded away from zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from numba import njit

from sitl_sim.model import A1, A2, A3, A4, A5, B, B1, B2, B3, G, M, OMEGA_MAX, pack_params
from sitl_sim.quad_params import QuadParams

DEFAULT_TILT_LIMIT_RAD = math.radians(35.0)
DEFAULT_LAMBDAS: tuple[float, ...] = (2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 12.0, 12.0, 12.0, 12.0, 6.0, 6.0)
"""λ1..λ12 of eq. (36)-(43), 1/s; the module docstring says why."""
MIN_THRUST_COSINE = 0.5
MIN_THRUST_FRACTION = 0.05


@dataclass(frozen=True, kw_only=True)
class BacksteppingGains:
    """λ1..λ12 of eq. (36)-(43) (positive, 1/s) and the tilt limit (rad)."""

    lambdas: tuple[float, ...] = DEFAULT_LAMBDAS
    tilt_limit_rad: float = DEFAULT_TILT_LIMIT_RAD

    def __post_init__(self) -> None:
        if len(self.lambdas) != 12:
            raise ValueError(f"BacksteppingGains.lambdas needs 12 values, got {len(self.lambdas)}")
        for i, lam in enumerate(self.lambdas, start=1):
            if not (math.isfinite(lam) and lam > 0):
                raise ValueError(f"BacksteppingGains.lambdas: λ{i} must be positive, got {lam!r}")
        if not 0 < self.tilt_limit_rad < math.radians(80):
            raise ValueError(f"BacksteppingGains.tilt_limit_rad must be in (0, 80°), got {self.tilt_limit_rad!r}")

    def loop(self, index: int) -> tuple[float, float]:
        """(stiffness 1+λaλb, damping λa+λb) of loop 0..5: z, x, y, roll, pitch, yaw."""
        la, lb = self.lambdas[2 * index], self.lambdas[2 * index + 1]
        return 1.0 + la * lb, la + lb

    def pack(self) -> np.ndarray:
        """(1+λaλb, λa+λb) of the six loops, then sin(tilt limit): what the kernel reads."""
        return np.array([c for k in range(6) for c in self.loop(k)] + [math.sin(self.tilt_limit_rad)])

    def fastest_pole_radps(self) -> float:
        """Largest closed-loop pole magnitude over all six loops."""
        poles = [np.roots([1.0, damp, stiff]) for stiff, damp in map(self.loop, range(6))]
        return float(max(np.abs(p).max() for p in poles))


DEFAULT_GAINS = BacksteppingGains()


@dataclass
class Reference:
    """What each vehicle tracks, fleet arrays in the paper's frame (ENU, m, m/s, m/s², rad).

    ``track_pos`` (N, 3) is False on the axes where only velocity is commanded; ``track_yaw``
    (N,) is False where only a yaw rate is commanded.
    """

    pos_m: np.ndarray
    vel_mps: np.ndarray = field(default=None)  # type: ignore[assignment]
    acc_mps2: np.ndarray = field(default=None)  # type: ignore[assignment]
    track_pos: np.ndarray = field(default=None)  # type: ignore[assignment]
    yaw_rad: np.ndarray = field(default=None)  # type: ignore[assignment]
    yaw_rate_radps: np.ndarray = field(default=None)  # type: ignore[assignment]
    track_yaw: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.pos_m = np.array(self.pos_m, dtype=float).reshape(-1, 3)
        n = self.pos_m.shape[0]
        self.vel_mps = np.zeros((n, 3)) if self.vel_mps is None else np.array(self.vel_mps, float).reshape(n, 3)
        self.acc_mps2 = np.zeros((n, 3)) if self.acc_mps2 is None else np.array(self.acc_mps2, float).reshape(n, 3)
        self.track_pos = (np.ones((n, 3), bool) if self.track_pos is None
                          else np.array(self.track_pos, bool).reshape(n, 3))
        self.yaw_rad = np.zeros(n) if self.yaw_rad is None else np.array(self.yaw_rad, float).reshape(n)
        self.yaw_rate_radps = (np.zeros(n) if self.yaw_rate_radps is None
                               else np.array(self.yaw_rate_radps, float).reshape(n))
        self.track_yaw = np.ones(n, bool) if self.track_yaw is None else np.array(self.track_yaw, bool).reshape(n)


@njit(cache=True)
def control_one(s: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray,
                track_pos: np.ndarray, ref_yaw: float, ref_yaw_rate: float, track_yaw: bool,
                omega: float, p: np.ndarray, g: np.ndarray, u: np.ndarray) -> None:
    """Eq. (36)-(43) for one vehicle: fills the wanted inputs u = (U1..U4).

    ``omega`` is Ω from the previous control sample (the rotor speeds depend on U2, U3, so
    the current Ω is not known yet; ERRATA.md eq. 41). Eq. (42) uses +φ̇Ωa4 so that it
    cancels the model's −φ̇Ωa4 of [10].
    """
    m = p[M]
    ex = ref_pos[0] - s[0] if track_pos[0] else 0.0
    ey = ref_pos[1] - s[1] if track_pos[1] else 0.0
    ez = ref_pos[2] - s[2] if track_pos[2] else 0.0
    phi, theta, psi = s[3], s[4], s[5]
    pr, qr, rr = s[9], s[10], s[11]

    acc_z = g[0] * ez + g[1] * (ref_vel[2] - s[8]) + ref_acc[2] + p[G]
    thrust_cos = max(math.cos(phi) * math.cos(theta), MIN_THRUST_COSINE)
    max_thrust = 4.0 * p[B] * p[OMEGA_MAX] * p[OMEGA_MAX]
    u1 = min(max(m * acc_z / thrust_cos, MIN_THRUST_FRACTION * m * p[G]), max_thrust)  # (36)

    ux = m * (g[2] * ex + g[3] * (ref_vel[0] - s[6]) + ref_acc[0]) / u1  # (37)
    uy = m * (g[4] * ey + g[5] * (ref_vel[1] - s[7]) + ref_acc[1]) / u1  # (38)
    horizontal = math.hypot(ux, uy)
    if horizontal > g[12]:
        ux *= g[12] / horizontal
        uy *= g[12] / horizontal

    psi_d = ref_yaw if track_yaw else psi
    spsi, cpsi = math.sin(psi_d), math.cos(psi_d)
    phi_d = math.asin(min(max(ux * spsi - uy * cpsi, -1.0), 1.0))  # (39)
    theta_d = math.asin(min(max((ux * cpsi + uy * spsi) / math.cos(phi_d), -1.0), 1.0))  # (40)

    u[0] = u1
    u[1] = (g[6] * (phi_d - phi) - g[7] * pr - qr * rr * p[A1] - qr * omega * p[A2]) / p[B1]  # (41)
    u[2] = (g[8] * (theta_d - theta) - g[9] * qr - pr * rr * p[A3] + pr * omega * p[A4]) / p[B2]  # (42)
    yaw_err = 0.0
    if track_yaw:
        yaw_err = (psi_d - psi + math.pi) % (2.0 * math.pi) - math.pi
    u[3] = (g[10] * yaw_err + g[11] * (ref_yaw_rate - rr) - pr * qr * p[A5]) / p[B3]  # (43)


@njit(cache=True)
def _control_rows(s, ref_pos, ref_vel, ref_acc, track_pos, ref_yaw, ref_yaw_rate, track_yaw,
                  omega, p, g, u) -> None:
    for i in range(s.shape[0]):
        control_one(s[i], ref_pos[i], ref_vel[i], ref_acc[i], track_pos[i], ref_yaw[i],
                    ref_yaw_rate[i], track_yaw[i], omega[i], p, g, u[i])


def backstepping_inputs(state: np.ndarray, ref: Reference, omega_gyro: np.ndarray,
                        params: QuadParams, gains: BacksteppingGains) -> np.ndarray:
    """Wanted inputs U (N, 4) = (U1..U4) from eq. (36)-(43), see :func:`control_one`."""
    s = np.ascontiguousarray(state, dtype=np.float64).reshape(-1, 12)
    u = np.empty((s.shape[0], 4))
    _control_rows(s, ref.pos_m, ref.vel_mps, ref.acc_mps2, ref.track_pos, ref.yaw_rad,
                  ref.yaw_rate_radps, ref.track_yaw, np.ascontiguousarray(omega_gyro, dtype=np.float64),
                  pack_params(params), gains.pack(), u)
    return u


@dataclass(frozen=True, kw_only=True)
class SetpointShaping:
    """ArduCopter's jerk-limited shaping of horizontal position setpoints (an option; the paper's
    vehicle tracks its setpoints as they come).

    In GUIDED, ArduCopter does not track a SET_POSITION_TARGET_LOCAL_NED directly: each 400 Hz loop
    its AC_PosControl moves a desired state (position, velocity, acceleration) toward the commanded
    one (``input_pos_vel_accel_NE_m`` → ``shape_pos_vel_accel_xy`` of AP_Math/control.cpp): a
    square-root position correction with gain k_v = jerk/accel, a correction acceleration bounded by
    ``accel_max_mps2``, the commanded acceleration added as feed-forward, and the total acceleration
    changed by at most ``jerk_max_mpss`` per second; the vehicle's PID loops then track that desired
    state. A step in the commanded acceleration (the formation law's force jumps where a neighbour
    enters N^α or comes close) thus reaches the vehicle over acc/jerk seconds, not at once.

    Attributes:
        accel_max_mps2: correction acceleration limit; ArduCopter WPNAV_ACCEL (250 cm/s² by default
            in 4.7, the guided mode's horizontal limit), m/s².
        jerk_max_mpss: jerk limit; ArduCopter PSC_JERK_XY (5 m/s³ by default), m/s³.
    """

    accel_max_mps2: float
    jerk_max_mpss: float

    def __post_init__(self) -> None:
        for name in ("accel_max_mps2", "jerk_max_mpss"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SetpointShaping.{name} must be a positive finite number, got {value!r}")

    def pack(self) -> np.ndarray:
        """(accel_max, jerk_max): what the kernel reads."""
        return np.array([self.accel_max_mps2, self.jerk_max_mpss])


ARDUCOPTER_SHAPING = SetpointShaping(accel_max_mps2=2.5, jerk_max_mpss=5.0)
"""ArduCopter 4.7's defaults, read from the SITL (WPNAV_ACCEL 250 cm/s², PSC_JERK_XY 5 m/s³)."""

SHAPED_SIZE = 6  # the shaped horizontal state of one vehicle: x, y, vx, vy, ax, ay


@njit(cache=True)
def _sqrt_controller(error: float, gain: float, second_order_limit: float, dt: float) -> float:
    """AP_Math's sqrt_controller for a non-negative error: linear near zero, √ beyond, never past it in dt."""
    linear = second_order_limit / (gain * gain)
    correction = math.sqrt(2.0 * second_order_limit * (error - 0.5 * linear)) if error > linear else error * gain
    return min(correction, error / dt)


@njit(cache=True)
def shape_one(d: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray,
              track_pos: np.ndarray, limits: np.ndarray, dt: float) -> None:
    """One step of :class:`SetpointShaping` for one vehicle: advances its shaped state ``d`` (6,) by ``dt``
    toward the commanded horizontal (position, velocity, acceleration); axes without a position
    command shape velocity alone."""
    accel_max, jerk_max = limits[0], limits[1]
    k_v = jerk_max / accel_max
    for k in range(2):
        d[k] += d[2 + k] * dt + 0.5 * d[4 + k] * dt * dt
        d[2 + k] += d[4 + k] * dt
    ex = ref_pos[0] - d[0] if track_pos[0] else 0.0
    ey = ref_pos[1] - d[1] if track_pos[1] else 0.0
    error = math.hypot(ex, ey)
    vx, vy = ref_vel[0], ref_vel[1]
    if error > 0.0:
        correction = _sqrt_controller(error, k_v, accel_max, dt) / error
        vx += ex * correction
        vy += ey * correction
    ax, ay = (vx - d[2]) * k_v, (vy - d[3]) * k_v
    norm = math.hypot(ax, ay)
    if norm > accel_max:
        ax *= accel_max / norm
        ay *= accel_max / norm
    dax, day = ax + ref_acc[0] - d[4], ay + ref_acc[1] - d[5]
    step = math.hypot(dax, day)
    if step > jerk_max * dt:
        dax *= jerk_max * dt / step
        day *= jerk_max * dt / step
    d[4] += dax
    d[5] += day
