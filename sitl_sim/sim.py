"""A fleet of quadrotors flying their backstepping loops: physics and control, no I/O.

Each physics step samples the controller (eq. 36-43) on the current state, holds the rotor
speeds over the step (zero-order hold, as an ESC update would) and integrates the model
(eq. 32-35) with RK4. The ground is the plane z = 0: a vehicle that touches it with less
thrust than its weight rests there, level and still. :meth:`QuadrotorFleet.advance` runs
many steps for the whole fleet in one compiled call.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from sitl_sim.control import (DEFAULT_GAINS, SHAPED_SIZE, BacksteppingGains, Reference, SetpointShaping, control_one,
                              shape_one)
from sitl_sim.model import B, G, M, STATE_SIZE, pack_params, rk4_one, rotor_speeds_one
from sitl_sim.defaults import DEFAULT_PHYSICS_HZ
from sitl_sim.quad_params import DEFAULT_QUAD, QuadParams

# Sampled control needs several steps per time constant of its fastest loop.
MIN_STEPS_PER_FASTEST_TIME_CONSTANT = 10.0


def hover_state(pos_m: np.ndarray, yaw_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """States (N, 12) at rest at ``pos_m`` (N, 3), level, heading ``yaw_rad``."""
    pos = np.asarray(pos_m, dtype=float).reshape(-1, 3)
    state = np.zeros((pos.shape[0], STATE_SIZE))
    state[:, 0:3] = pos
    state[:, 5] = yaw_rad
    return state


@njit(cache=True)
def _advance(state, ref_pos, ref_vel, ref_acc, track_pos, ref_yaw, ref_yaw_rate, track_yaw,
             motors_on, omega, speeds, p, g, dt, steps, shaped, shaping) -> None:
    work = np.empty((6, 12))
    u = np.empty(4)
    weight = p[M] * p[G]
    shape = shaping.size > 0
    for i in range(state.shape[0]):
        s = state[i]
        w = speeds[i]
        d = shaped[i]
        if shape:
            pos, vel, acc = ref_pos[i].copy(), ref_vel[i].copy(), ref_acc[i].copy()
        else:
            pos, vel, acc = ref_pos[i], ref_vel[i], ref_acc[i]
        for _ in range(steps):
            if shape:
                if not motors_on[i] or s[2] <= 0.0:  # on the ground the shaped state is the vehicle's
                    d[0], d[1], d[2], d[3], d[4], d[5] = s[0], s[1], s[6], s[7], 0.0, 0.0
                else:
                    shape_one(d, ref_pos[i], ref_vel[i], ref_acc[i], track_pos[i], shaping, dt)
                pos[0], pos[1], vel[0], vel[1], acc[0], acc[1] = d[0], d[1], d[2], d[3], d[4], d[5]
            if motors_on[i]:
                control_one(s, pos, vel, acc, track_pos[i], ref_yaw[i],
                            ref_yaw_rate[i], track_yaw[i], omega[i], p, g[i], u)
                rotor_speeds_one(u, p, w)
            else:
                w[:] = 0.0
            omega[i] = rk4_one(s, w, dt, p, work)
            if s[2] <= 0.0:
                s[2] = 0.0
                s[8] = max(s[8], 0.0)
                if p[B] * (w[0] ** 2 + w[1] ** 2 + w[2] ** 2 + w[3] ** 2) <= weight:
                    s[3] = 0.0
                    s[4] = 0.0
                    s[6:12] = 0.0


class QuadrotorFleet:
    """N quadrotors, each tracking its row of :attr:`reference`.

    Args:
        state0: initial states (N, 12), see :mod:`sitl_sim.model` for the layout.
        params: vehicle constants (Table I).
        gains: backstepping λ and tilt limit.
        physics_hz: physics and control rate; at least 10 steps per time constant of the
            fastest closed loop (120 Hz for the default gains).
        shaping: shape the horizontal setpoints as ArduCopter does (:class:`SetpointShaping`)
            before the loops track them; None (the paper's vehicle): track them as they come.
    """

    def __init__(self, state0: np.ndarray, *, params: QuadParams = DEFAULT_QUAD,
                 gains: BacksteppingGains = DEFAULT_GAINS,
                 physics_hz: float = DEFAULT_PHYSICS_HZ, shaping: SetpointShaping | None = None) -> None:
        minimum_hz = MIN_STEPS_PER_FASTEST_TIME_CONSTANT * gains.fastest_pole_radps()
        if not np.isfinite(physics_hz) or physics_hz < minimum_hz:
            raise ValueError(
                f"physics_hz must be at least {minimum_hz:.0f} Hz for these gains "
                f"(fastest loop pole {gains.fastest_pole_radps():.1f} rad/s), got {physics_hz!r}")
        self.state = np.array(state0, dtype=float).reshape(-1, STATE_SIZE)
        self.params = params
        self.gains = gains
        self.dt_s = 1.0 / physics_hz
        self.t_s = 0.0
        n = self.state.shape[0]
        self.reference = Reference(pos_m=self.state[:, 0:3].copy(), yaw_rad=self.state[:, 5].copy())
        self.motors_on = np.ones(n, dtype=bool)
        self.rotor_speeds_radps = np.zeros((n, 4))
        self._omega_gyro = np.zeros(n)
        self._packed_params = pack_params(params)
        self._packed_gains = np.tile(gains.pack(), (n, 1))
        self._shaping = shaping.pack() if shaping is not None else np.empty(0)
        self._shaped = np.zeros((n, SHAPED_SIZE))
        self._shaped[:, 0:2] = self.state[:, 0:2]
        self._shaped[:, 2:4] = self.state[:, 6:8]
        self._carry_s = 0.0

    @property
    def count(self) -> int:
        return self.state.shape[0]

    @property
    def pos_m(self) -> np.ndarray:
        return self.state[:, 0:3]

    @property
    def vel_mps(self) -> np.ndarray:
        return self.state[:, 6:9]

    @property
    def euler_rad(self) -> np.ndarray:
        return self.state[:, 3:6]

    @property
    def tilt_rad(self) -> np.ndarray:
        """Angle between body z and world z, arccos(cos φ cos θ)."""
        c = np.cos(self.state[:, 3]) * np.cos(self.state[:, 4])
        return np.arccos(np.clip(c, -1.0, 1.0))

    @property
    def on_ground(self) -> np.ndarray:
        return self.state[:, 2] <= 0.0

    def set_gains(self, index: int, gains: BacksteppingGains) -> None:
        """Give vehicle ``index`` its own gains (a PARAM_SET of a λ or the tilt limit)."""
        minimum_hz = MIN_STEPS_PER_FASTEST_TIME_CONSTANT * gains.fastest_pole_radps()
        if minimum_hz * self.dt_s > 1.0:
            raise ValueError(f"gains need physics at {minimum_hz:.0f} Hz, running at {1 / self.dt_s:.0f} Hz")
        self._packed_gains[index] = gains.pack()

    def step(self, steps: int = 1) -> None:
        """Run ``steps`` physics steps for the whole fleet."""
        ref = self.reference
        _advance(self.state, ref.pos_m, ref.vel_mps, ref.acc_mps2, ref.track_pos, ref.yaw_rad,
                 ref.yaw_rate_radps, ref.track_yaw, self.motors_on, self._omega_gyro,
                 self.rotor_speeds_radps, self._packed_params, self._packed_gains, self.dt_s, steps,
                 self._shaped, self._shaping)
        self.t_s += steps * self.dt_s

    def advance(self, duration_s: float) -> None:
        """Run whole physics steps covering ``duration_s`` (the remainder carries over)."""
        self._carry_s += duration_s
        steps = int(self._carry_s / self.dt_s + 1e-9)
        self._carry_s -= steps * self.dt_s
        if steps:
            self.step(steps)
