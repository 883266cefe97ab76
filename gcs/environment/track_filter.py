"""The track filter: an alpha-beta (g-h) filter on position, per axis, at irregular sample times.

One filter per tracked body (a live target, an ADS-B aircraft, a MAVLink vehicle not in the
formation). Each sample z at time t (the sender's own time, moved onto the formation's clock
by :mod:`gcs.environment.sender_clock`) corrects the prediction x⁻ = x + v·Δt by the residual
r = z − x⁻: x = x⁻ + α r, v = v + (β/Δt) r. A sample that carries the sender's velocity
(FOLLOW_TARGET, GLOBAL_POSITION_INT, ADSB_VEHICLE with its velocity flag) sets v to it: a
sender's own velocity is better than any difference of its positions.

Tuning: α = 0.5, β = α²/(2 − α) = 1/6, the Benedict-Bordner pair (the least squared error for a
step in velocity at a given noise gain). A constant velocity is tracked without lag; after a
turn or a stop the error decays over a few samples. ``python -m tools.track_filter_lag`` prints
the measured lag at the report times (README, "The live world"): a 5 m/s body that turns by
90° is off by at most 0.94 m and within 0.1 m again 1.6 s later with reports at 5 Hz that carry
no velocity (2 Hz: 2.36 m and 4.5 s); with the reported velocity it is followed at once.

Between samples the filter extrapolates at constant velocity (:meth:`AlphaBetaFilter.predict`):
that is how a report's age and the link's latency are made up for, and how a silent track is
carried (:mod:`gcs.environment.tracks` bounds how long).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_ALPHA = 0.5
DEFAULT_BETA = DEFAULT_ALPHA ** 2 / (2.0 - DEFAULT_ALPHA)  # Benedict-Bordner


@dataclass(frozen=True, kw_only=True)
class FilterGains:
    """α (position) and β (velocity) gains, both in (0, 1] and (0, 2) with 4 − 2α − β > 0 (stability)."""

    alpha: float = DEFAULT_ALPHA
    beta: float = DEFAULT_BETA

    def __post_init__(self) -> None:
        if not (0.0 < self.alpha <= 1.0 and 0.0 < self.beta < 2.0 and 4.0 - 2.0 * self.alpha - self.beta > 0.0):
            raise ValueError(f"alpha-beta gains ({self.alpha!r}, {self.beta!r}) do not give a stable filter")


class AlphaBetaFilter:
    """Position and velocity (3,) of one body, fleet frame (ENU, m and m/s), from its samples.

    Args:
        t_s: time of the first sample, s (formation clock).
        pos_m: its position (3,), m.
        vel_mps: its velocity (3,), m/s, if the sender gave one (else zero until the second sample).
        gains: α and β.
    """

    __slots__ = ("gains", "t_s", "pos_m", "vel_mps", "samples")

    def __init__(self, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray | None = None, *,
                 gains: FilterGains = FilterGains()) -> None:
        self.gains = gains
        self.t_s = float(t_s)
        self.pos_m = np.array(pos_m, dtype=float)
        self.vel_mps = np.zeros(3) if vel_mps is None else np.array(vel_mps, dtype=float)
        self.samples = 1

    def update(self, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray | None = None) -> None:
        """Take the sample of time ``t_s`` (after the last one: the caller drops older samples)."""
        dt = t_s - self.t_s
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"samples must come in time order: {t_s!r} after {self.t_s!r}")
        predicted = self.pos_m + self.vel_mps * dt
        residual = np.asarray(pos_m, dtype=float) - predicted
        self.pos_m = predicted + self.gains.alpha * residual
        if vel_mps is not None:
            self.vel_mps = np.array(vel_mps, dtype=float)
        elif self.samples == 1:  # the first difference: nothing better is known yet
            self.vel_mps = residual / dt
            self.pos_m = np.array(pos_m, dtype=float)
        else:
            self.vel_mps = self.vel_mps + (self.gains.beta / dt) * residual
        self.t_s = float(t_s)
        self.samples += 1

    def predict(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at ``t_s`` (extrapolated at constant velocity from the last sample)."""
        return self.pos_m + self.vel_mps * (t_s - self.t_s), self.vel_mps.copy()
