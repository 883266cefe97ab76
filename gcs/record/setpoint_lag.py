"""How far a vehicle trails its setpoints: one definition for the offline run and a MAVLink flight.

A formation tick of period dt sends each vehicle the state it should have at the end of the
tick. Setpoint k's lag is how far the vehicle, measured at that instant, is behind it along the
setpoints' motion (the direction from setpoint k − 1 to k): (p_sp,k − p_k) · u_k. Negative is
ahead. Where the setpoints stand still (slower than :data:`AT_REST_MPS`) a lag has no direction
and counts as zero, as it is for a regulator at rest. Frames do not matter as long as both
arrays share one (ENU or NED: a dot product survives the axis swap).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AT_REST_MPS = 1e-3


@dataclass(frozen=True, kw_only=True)
class SetpointLag:
    """The means, over a window of ticks, of a vehicle's lag behind its setpoints and their speed.

    Attributes:
        lag_m: mean lag (negative: ahead), m.
        speed_mps: mean speed of the setpoints, m/s.
        ticks: how many ticks the means are over.
    """

    lag_m: float
    speed_mps: float
    ticks: int


def setpoint_lag(setpoints_m: np.ndarray, positions_m: np.ndarray, *, tick_s: float,
                 window_s: float) -> SetpointLag | None:
    """The :class:`SetpointLag` of the last ``window_s`` of ticks (all of them if fewer).

    Args:
        setpoints_m: (K, 3) the position setpoints of K consecutive ticks, m.
        positions_m: (K, 3) where the vehicle was at the instant each asked for (the end of its tick), m.
        tick_s: the ticks' period dt, s.
        window_s: how much of the end to average over, s.

    Returns:
        None with fewer than two setpoints (the first has no direction of motion).
    """
    sp = np.asarray(setpoints_m, dtype=float).reshape(-1, 3)
    pos = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    if sp.shape != pos.shape:
        raise ValueError(f"setpoints_m {sp.shape} and positions_m {pos.shape} must match")
    if len(sp) < 2:
        return None
    step = np.diff(sp, axis=0)
    distance = np.linalg.norm(step, axis=1)
    moving = distance > AT_REST_MPS * tick_s
    lag = np.zeros(len(step))
    lag[moving] = np.einsum("ij,ij->i", (sp[1:] - pos[1:])[moving], step[moving]) / distance[moving]
    window = slice(-max(1, round(window_s / tick_s)), None)
    return SetpointLag(lag_m=float(lag[window].mean()), speed_mps=float(distance[window].mean() / tick_s),
                       ticks=len(lag[window]))
