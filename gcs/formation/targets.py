"""Motion models of the target p_t(t) and of the obstacles p_o(t). Pure numpy.

Time t_s is seconds since the formation started. Velocities are the v_t of eq. (6) and the
v_o of eq. (10), (20): the law damps motion relative to them, so the models give them
exactly rather than by differencing positions.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


def _frozen(value: np.ndarray | list, shape: tuple[int | None, ...], name: str) -> np.ndarray:
    """A read-only float copy of ``value``; ``shape`` may hold None for any length."""
    array = np.array(value, dtype=float)
    if array.ndim != len(shape) or any(s is not None and a != s for a, s in zip(array.shape, shape)):
        wanted = "(" + ", ".join("M" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {wanted}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    array.setflags(write=False)
    return array


class TargetModel(Protocol):
    """Anything that gives the target position and velocity at a time."""

    def position_m(self, t_s: float) -> np.ndarray:
        """p_t (3,), m."""
        ...

    def velocity_mps(self, t_s: float) -> np.ndarray:
        """v_t (3,), m/s."""
        ...


@dataclass(frozen=True, kw_only=True, eq=False)
class StaticTarget:
    """A target at rest at ``pos_m`` (3,), as in case 1."""

    pos_m: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos_m", _frozen(self.pos_m, (3,), "pos_m"))

    def position_m(self, t_s: float) -> np.ndarray:
        return self.pos_m.copy()

    def velocity_mps(self, t_s: float) -> np.ndarray:
        return np.zeros(3)


@dataclass(frozen=True, kw_only=True, eq=False)
class ConstantVelocityTarget:
    """A target on the line p(t) = pos0_m + vel_mps·t, e.g. the paper's (0.3t + a, −0.2t + b)."""

    pos0_m: np.ndarray
    vel_mps: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos0_m", _frozen(self.pos0_m, (3,), "pos0_m"))
        object.__setattr__(self, "vel_mps", _frozen(self.vel_mps, (3,), "vel_mps"))

    def position_m(self, t_s: float) -> np.ndarray:
        return self.pos0_m + self.vel_mps * t_s

    def velocity_mps(self, t_s: float) -> np.ndarray:
        return self.vel_mps.copy()


@dataclass(frozen=True, kw_only=True, eq=False)
class WaypointTarget:
    """A target flying the polyline ``points_m`` (K, 3) at ``speed_mps``, holding at the end.

    It is at the first point at t = 0 (and before), and at rest once it reaches the last.
    """

    points_m: np.ndarray
    speed_mps: float
    _start_m: np.ndarray = field(init=False, repr=False)
    _unit: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        points = _frozen(self.points_m, (None, 3), "points_m")
        if points.shape[0] < 2:
            raise ValueError(f"points_m needs at least 2 waypoints, got {points.shape[0]}")
        if not (np.isfinite(self.speed_mps) and self.speed_mps > 0):
            raise ValueError(f"speed_mps must be positive, got {self.speed_mps!r}")
        seg = np.diff(points, axis=0)
        length = np.linalg.norm(seg, axis=1)
        if (length == 0).any():
            raise ValueError("points_m must not repeat a waypoint consecutively")
        object.__setattr__(self, "points_m", points)
        object.__setattr__(self, "_start_m", np.concatenate(([0.0], np.cumsum(length))))
        object.__setattr__(self, "_unit", seg / length[:, None])

    @property
    def path_length_m(self) -> float:
        return float(self._start_m[-1])

    def _segment(self, t_s: float) -> tuple[int, float]:
        s = min(max(self.speed_mps * t_s, 0.0), self.path_length_m)
        k = int(np.searchsorted(self._start_m, s, side="right")) - 1
        k = min(k, self._unit.shape[0] - 1)
        return k, s - self._start_m[k]

    def position_m(self, t_s: float) -> np.ndarray:
        k, along = self._segment(t_s)
        return self.points_m[k] + along * self._unit[k]

    def velocity_mps(self, t_s: float) -> np.ndarray:
        if t_s < 0 or self.speed_mps * t_s >= self.path_length_m:
            return np.zeros(3)
        k, _ = self._segment(t_s)
        return self.speed_mps * self._unit[k]


@dataclass(frozen=True, kw_only=True, eq=False)
class Obstacles:
    """M point obstacles, each static or moving at a constant known velocity.

    Attributes:
        pos0_m: positions at t = 0 (M, 3), m; M may be 0.
        vel_mps: velocities (M, 3), m/s; zeros when omitted (the paper's static obstacles).
    """

    pos0_m: np.ndarray
    vel_mps: np.ndarray | None = None

    def __post_init__(self) -> None:
        pos = _frozen(self.pos0_m, (None, 3), "pos0_m")
        vel = np.zeros_like(pos) if self.vel_mps is None else self.vel_mps
        object.__setattr__(self, "pos0_m", pos)
        object.__setattr__(self, "vel_mps", _frozen(vel, pos.shape, "vel_mps"))

    @classmethod
    def none(cls) -> Obstacles:
        """No obstacles."""
        return cls(pos0_m=np.empty((0, 3)))

    @property
    def count(self) -> int:
        return self.pos0_m.shape[0]

    def position_m(self, t_s: float) -> np.ndarray:
        """p_o (M, 3), m."""
        return self.pos0_m + self.vel_mps * t_s

    def velocity_mps(self, t_s: float) -> np.ndarray:
        """v_o (M, 3), m/s."""
        return np.array(self.vel_mps)
