"""The Bouabdallah quadrotor model, eq. (32)-(35), for N vehicles at once. No I/O.

State rows are ``[x, y, z, φ, θ, ψ, ẋ, ẏ, ż, φ̇, θ̇, ψ̇]`` in the paper's frame (x east,
y north, z up; metres, radians, per second). As in [10], the Euler-angle rates stand in
for the body rates (the small-angle model the backstepping design assumes).

Speed: numpy's per-call overhead (~0.5 ms for one vectorised RK4 step, whatever N) made
the physics far slower than the fleet needs, so the per-vehicle math is written once as
numba-compiled scalar kernels; the public functions take and return fleet arrays.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sitl_sim.quad_params import QuadParams

STATE_SIZE = 12
POS = slice(0, 3)
EULER = slice(3, 6)
VEL = slice(6, 9)
RATES = slice(9, 12)

# Layout of the packed constant vector the kernels read (see pack_params).
M, G, B, D, A1, A2, A3, A4, A5, B1, B2, B3, OMEGA_MAX = range(13)


def pack_params(params: QuadParams) -> np.ndarray:
    """The constants the kernels need, as one float64 vector (indices M, G, B, ... above)."""
    return np.array([params.mass_kg, params.gravity_mps2, params.thrust_factor_ns2, params.drag_factor,
                     params.a1, params.a2, params.a3, params.a4, params.a5,
                     params.b1, params.b2, params.b3, params.omega_max_radps], dtype=np.float64)


@njit(cache=True)
def mix_one(w: np.ndarray, p: np.ndarray, u: np.ndarray) -> float:
    """Eq. (35) for one vehicle: fills u = (U1..U4) from rotor speeds w, returns Ω."""
    s0, s1, s2, s3 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
    b = p[B]
    u[0] = b * (s0 + s1 + s2 + s3)
    u[1] = b * (s3 - s1)
    u[2] = b * (s2 - s0)
    u[3] = p[D] * b * (s1 + s3 - s0 - s2)
    return w[1] + w[3] - w[0] - w[2]


@njit(cache=True)
def rotor_speeds_one(u: np.ndarray, p: np.ndarray, w: np.ndarray) -> None:
    """Inverse of eq. (35) for one vehicle, within [0, ω_max]; fills w.

    ω² = c + δ with c the collective share U1/4b and δ the differential part that makes
    the torques. When the wanted inputs do not fit the rotor limits, the torques win over
    the collective (c is clipped into the range δ leaves free), and only if the torques
    alone do not fit are they scaled down: attitude authority keeps a saturated quadrotor
    upright, so it is the last thing given up.
    """
    b = p[B]
    s_max = p[OMEGA_MAX] * p[OMEGA_MAX]
    collective = u[0] / (4.0 * b)
    roll = u[1] / (2.0 * b)
    pitch = u[2] / (2.0 * b)
    yaw = u[3] / (4.0 * p[D] * b)
    d0, d1, d2, d3 = -yaw - pitch, yaw - roll, -yaw + pitch, yaw + roll
    lo = min(min(d0, d1), min(d2, d3))
    hi = max(max(d0, d1), max(d2, d3))
    if hi - lo > s_max:
        scale = s_max / (hi - lo)
        d0, d1, d2, d3 = d0 * scale, d1 * scale, d2 * scale, d3 * scale
        lo, hi = lo * scale, hi * scale
    collective = min(max(collective, -lo), s_max - hi)
    w[0] = math.sqrt(min(max(collective + d0, 0.0), s_max))
    w[1] = math.sqrt(min(max(collective + d1, 0.0), s_max))
    w[2] = math.sqrt(min(max(collective + d2, 0.0), s_max))
    w[3] = math.sqrt(min(max(collective + d3, 0.0), s_max))


@njit(cache=True)
def derivative_one(s: np.ndarray, u: np.ndarray, omega: float, p: np.ndarray, out: np.ndarray) -> None:
    """Eq. (32)-(33) for one vehicle, as the errata reads (33) ([10]).

    φ̈ = θ̇ψ̇a1 + θ̇Ωa2 + b1U2,  θ̈ = φ̇ψ̇a3 − φ̇Ωa4 + b2U3,  ψ̈ = φ̇θ̇a5 + b3U4.
    """
    cphi, sphi = math.cos(s[3]), math.sin(s[3])
    cth, sth = math.cos(s[4]), math.sin(s[4])
    cpsi, spsi = math.cos(s[5]), math.sin(s[5])
    acc = u[0] / p[M]
    for k in range(6):
        out[k] = s[k + 6]
    out[6] = (cphi * sth * cpsi + sphi * spsi) * acc
    out[7] = (cphi * sth * spsi - sphi * cpsi) * acc
    out[8] = cphi * cth * acc - p[G]
    pr, qr, rr = s[9], s[10], s[11]
    out[9] = qr * rr * p[A1] + qr * omega * p[A2] + p[B1] * u[1]
    out[10] = pr * rr * p[A3] - pr * omega * p[A4] + p[B2] * u[2]
    out[11] = pr * qr * p[A5] + p[B3] * u[3]


@njit(cache=True)
def rk4_one(s: np.ndarray, w: np.ndarray, dt: float, p: np.ndarray, work: np.ndarray) -> float:
    """One classical RK4 step in place on s, rotor speeds w held; returns Ω. work: (6, 12)."""
    u = work[5, :4]
    omega = mix_one(w, p, u)
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    derivative_one(s, u, omega, p, k1)
    for k in range(12):
        tmp[k] = s[k] + 0.5 * dt * k1[k]
    derivative_one(tmp, u, omega, p, k2)
    for k in range(12):
        tmp[k] = s[k] + 0.5 * dt * k2[k]
    derivative_one(tmp, u, omega, p, k3)
    for k in range(12):
        tmp[k] = s[k] + dt * k3[k]
    derivative_one(tmp, u, omega, p, k4)
    for k in range(12):
        s[k] += dt / 6.0 * (k1[k] + 2.0 * (k2[k] + k3[k]) + k4[k])
    return omega


@njit(cache=True)
def _mixer_rows(w: np.ndarray, p: np.ndarray, u: np.ndarray, omega: np.ndarray) -> None:
    for i in range(w.shape[0]):
        omega[i] = mix_one(w[i], p, u[i])


@njit(cache=True)
def _rotor_speeds_rows(u: np.ndarray, p: np.ndarray, w: np.ndarray) -> None:
    for i in range(u.shape[0]):
        rotor_speeds_one(u[i], p, w[i])


@njit(cache=True)
def _derivative_rows(s: np.ndarray, u: np.ndarray, omega: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    for i in range(s.shape[0]):
        derivative_one(s[i], u[i], omega[i], p, out[i])


@njit(cache=True)
def _rk4_rows(s: np.ndarray, w: np.ndarray, dt: float, p: np.ndarray) -> None:
    work = np.empty((6, 12))
    for i in range(s.shape[0]):
        rk4_one(s[i], w[i], dt, p, work)


def mixer(rotor_speeds_radps: np.ndarray, params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (35): rotor speeds (N, 4) to inputs U (N, 4) = (U1..U4) and Ω (N,).

    U1 = bΣω², U2 = b(ω4² − ω2²), U3 = b(ω3² − ω1²), U4 = d b(−ω1² + ω2² − ω3² + ω4²),
    Ω = ω2 + ω4 − ω1 − ω3 (the gyroscopic rotor speed of eq. 33).
    """
    w = np.ascontiguousarray(rotor_speeds_radps, dtype=np.float64).reshape(-1, 4)
    u = np.empty_like(w)
    omega = np.empty(w.shape[0])
    _mixer_rows(w, pack_params(params), u, omega)
    return u, omega


def rotor_speeds(inputs: np.ndarray, params: QuadParams) -> np.ndarray:
    """Inverse of eq. (35): wanted U (N, 4) to rotor speeds (N, 4) within [0, ω_max]."""
    u = np.ascontiguousarray(inputs, dtype=np.float64).reshape(-1, 4)
    w = np.empty_like(u)
    _rotor_speeds_rows(u, pack_params(params), w)
    return w


def derivatives(state: np.ndarray, inputs: np.ndarray, omega_gyro: np.ndarray,
                params: QuadParams) -> np.ndarray:
    """State derivative (N, 12) of eq. (32)-(33) for inputs U (N, 4) and Ω (N,)."""
    s = np.ascontiguousarray(state, dtype=np.float64).reshape(-1, STATE_SIZE)
    out = np.empty_like(s)
    _derivative_rows(s, np.ascontiguousarray(inputs, dtype=np.float64).reshape(-1, 4),
                     np.ascontiguousarray(omega_gyro, dtype=np.float64).reshape(-1), pack_params(params), out)
    return out


def rk4_step(state: np.ndarray, rotor_speeds_radps: np.ndarray, dt_s: float,
             params: QuadParams) -> np.ndarray:
    """One classical Runge-Kutta step of length dt_s, rotor speeds held over the step."""
    s = np.array(state, dtype=np.float64).reshape(-1, STATE_SIZE)
    _rk4_rows(s, np.ascontiguousarray(rotor_speeds_radps, dtype=np.float64).reshape(-1, 4),
              float(dt_s), pack_params(params))
    return s
