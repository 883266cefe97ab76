"""The potential fields of section III as functions of distance. Pure numpy, vectorised.

Every pair of functions gives a potential V(d) (J) and its scalar force F(d) = −dV/dd (N).
The force on body i is F·n with n = (p_i − p_j)/‖p_i − p_j‖ pointing away from the other
body, so F > 0 repels and F < 0 attracts (ERRATA.md, conventions). Equations are read as
ERRATA.md reads them. At d = 0 every function returns its limit value as d → 0⁺; the
caller picks the direction (see :mod:`gcs.formation.law`).

Distances are arrays of any shape; results have the same shape.

Speed: each force law is written once, on one distance, as a numba-compiled scalar kernel
(``*_force_one``): :mod:`gcs.formation.law` calls it per interaction inside its compiled loop,
and the public ``*_force`` function maps the same code over an array as a ufunc. numpy's
per-call overhead (~µs per ``np.where``) would otherwise dominate a formation tick.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
from numba import njit, vectorize

def _lazy_ufunc(signatures: list[str], scalar: Callable[..., float]) -> Callable[..., np.ndarray]:
    """``scalar`` as a numba ufunc over arrays, built (or loaded from numba's cache) on first call:
    the control loop uses only the scalar kernels (``*_one``), and loading four ufuncs at import
    cost every ``gcs`` command 0.4 s of start-up."""
    ufunc = None

    def call(*args: Any) -> np.ndarray:
        nonlocal ufunc
        if ufunc is None:
            ufunc = vectorize(signatures, cache=True)(scalar)
        return ufunc(*args)
    return call


FarField = Literal["printed", "continuous", "linear"]
FAR_FIELD_READINGS: tuple[str, ...] = ("printed", "continuous", "linear")

# Table I, potential field, decimal commas read as points.
DEFAULT_R0_ALPHA_M = 20.0
DEFAULT_R_ALPHA_M = 30.0
DEFAULT_R_BETA_M = 30.0
DEFAULT_R_TAU_M = 50.0
DEFAULT_K_LT = 0.5
DEFAULT_K_VT = 0.8
DEFAULT_K_VJ = 0.8
DEFAULT_K_VL = 0.6
DEFAULT_K_VO = 0.6
DEFAULT_K_O = 100.0
DEFAULT_K_DELTA_M = 5.0
DEFAULT_K1 = 50.0
DEFAULT_K2_M = 1.2
DEFAULT_K3 = 0.06
DEFAULT_K4 = 0.01
DEFAULT_MASS_KG = 1.0
DEFAULT_FAR_FIELD: FarField = "printed"


class InvalidFieldParams(ValueError):
    """A :class:`FieldParams` value is out of range; ``field`` names the attribute."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"FieldParams.{field} {message}")
        self.field = field
        self.reason = message


@dataclass(frozen=True, kw_only=True)
class FieldParams:
    """Potential-field constants of Table I (values as printed) and the eq. (23) reading.

    Attributes:
        r0_alpha_m: r0^α, desired neighbour spacing, where (16) and (23) change sign, m.
        r_alpha_m: r^α, neighbourhood radius of (2), m.
        r_beta_m: r^β, obstacle detection radius of (11), (19), m.
        r_tau_m: r^τ, radius where the target attraction (8)-(9) saturates, m.
        k_lt: k_l^t, saturated leader-target attraction, N (slope k_lt/r_tau inside r^τ).
        k_vt: k_l^vt, leader-target damping (6), N s/m.
        k_vj: k_i^vj, member-neighbour damping (15), N s/m.
        k_vl: k_i^vl, member-leader damping (22), N s/m.
        k_vo: k_l^vo = k_i^vo, obstacle damping (10), (20), N s/m.
        k_o: k_l^o, obstacle repulsion gain (12), (21), N m.
        k_delta_m: k_l^δ, obstacle softening length (12), (21), m.
        k1: k_i^j1 = k_i^l1, member repulsion gain (18), (23), N m.
        k2_m: k_i^j2 = k_i^l2, member repulsion softening length (18), (23), m.
        k3: k_i^j3 = k_i^l3, member spring constant (16), (23), N/m.
        k4: k_i^l4, member-leader far-field constant (23): N ("printed"), N/m ("linear").
        mass_kg: m of the point-mass model (1), kg.
        far_field: reading of (23) beyond r^α: "printed" F = −k4, "continuous"
            F = −2 k3 (r^α − r0^α), "linear" F = −k4 d (ERRATA.md, eq. 23).
    """

    r0_alpha_m: float = DEFAULT_R0_ALPHA_M
    r_alpha_m: float = DEFAULT_R_ALPHA_M
    r_beta_m: float = DEFAULT_R_BETA_M
    r_tau_m: float = DEFAULT_R_TAU_M
    k_lt: float = DEFAULT_K_LT
    k_vt: float = DEFAULT_K_VT
    k_vj: float = DEFAULT_K_VJ
    k_vl: float = DEFAULT_K_VL
    k_vo: float = DEFAULT_K_VO
    k_o: float = DEFAULT_K_O
    k_delta_m: float = DEFAULT_K_DELTA_M
    k1: float = DEFAULT_K1
    k2_m: float = DEFAULT_K2_M
    k3: float = DEFAULT_K3
    k4: float = DEFAULT_K4
    mass_kg: float = DEFAULT_MASS_KG
    far_field: FarField = DEFAULT_FAR_FIELD

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "far_field":
                continue
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value > 0):
                raise InvalidFieldParams(f.name, f"must be a positive finite number, got {value!r}")
        if self.r0_alpha_m >= self.r_alpha_m:
            raise InvalidFieldParams(
                "r0_alpha_m", f"must be less than r_alpha_m ({self.r_alpha_m!r}), got {self.r0_alpha_m!r}")
        if self.far_field not in FAR_FIELD_READINGS:
            raise InvalidFieldParams(
                "far_field", f"must be one of {', '.join(FAR_FIELD_READINGS)}, got {self.far_field!r}")


DEFAULT_FIELD = FieldParams()


def _as_distance(d_m: np.ndarray | float) -> np.ndarray:
    return np.asarray(d_m, dtype=float)


def target_potential(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Leader-target potential, eq. (8): k d²/(2r^τ) inside r^τ, k (d − r^τ/2) outside."""
    d = _as_distance(d_m)
    k, r = params.k_lt, params.r_tau_m
    return np.where(d < r, k * d * d / (2.0 * r), k * (d - r / 2.0))


def _target_force(d: float, k_lt: float, r_tau: float) -> float:
    return -k_lt * d / r_tau if d < r_tau else -k_lt


target_force_one = njit(cache=True)(_target_force)
_target_force_ufunc = _lazy_ufunc(["float64(float64, float64, float64)"], _target_force)


def target_force(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Leader-target force, eq. (9): −(k/r^τ) d inside r^τ, saturated at −k outside."""
    return _target_force_ufunc(_as_distance(d_m), params.k_lt, params.r_tau_m)


def obstacle_potential(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Obstacle potential ½k_o((r^β+k_δ)/(d+k_δ) − 1)² for d ≤ r^β, else 0 (ERRATA eq. 12)."""
    d = _as_distance(d_m)
    q = (params.r_beta_m + params.k_delta_m) / (d + params.k_delta_m)
    return np.where(d <= params.r_beta_m, 0.5 * params.k_o * (q - 1.0) ** 2, 0.0)


def _obstacle_force(d: float, k_o: float, r_beta: float, k_delta: float) -> float:
    if not d <= r_beta:
        return 0.0
    a = r_beta + k_delta
    s = d + k_delta
    return k_o * (a / s - 1.0) * a / (s * s)


obstacle_force_one = njit(cache=True)(_obstacle_force)
_obstacle_force_ufunc = _lazy_ufunc(["float64(float64, float64, float64, float64)"], _obstacle_force)


def obstacle_force(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Obstacle repulsion, eq. (12)/(21); continuous, zero at and beyond r^β."""
    return _obstacle_force_ufunc(_as_distance(d_m), params.k_o, params.r_beta_m, params.k_delta_m)


def _repulsive_potential(d: np.ndarray, params: FieldParams) -> np.ndarray:
    q = (params.r0_alpha_m + params.k2_m) / (d + params.k2_m)
    return 0.5 * params.k1 * (q - 1.0) ** 2


@njit(cache=True)
def _repulsive_force(d: float, r0: float, k1: float, k2: float) -> float:
    # Unsquared form: −dV/dd of (16), as (23) prints it (ERRATA.md, eq. 18).
    a = r0 + k2
    s = d + k2
    return k1 * (a / s - 1.0) * a / (s * s)


def neighbour_potential(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Member-member potential, eq. (16); drops from k3(r^α − r0^α)² to 0 just past r^α."""
    d = _as_distance(d_m)
    r0, ra = params.r0_alpha_m, params.r_alpha_m
    spring = params.k3 * (d - r0) ** 2
    return np.where(d < r0, _repulsive_potential(d, params), np.where(d <= ra, spring, 0.0))


def _neighbour_force(d: float, r0: float, ra: float, k1: float, k2: float, k3: float) -> float:
    if d < r0:
        return _repulsive_force(d, r0, k1, k2)
    if d <= ra:
        return -2.0 * k3 * (d - r0)
    return 0.0


neighbour_force_one = njit(cache=True)(_neighbour_force)
_neighbour_force_ufunc = _lazy_ufunc(["float64(float64, float64, float64, float64, float64, float64)"],
                                     _neighbour_force)


def neighbour_force(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Member-member force, eq. (18) with the errata's unsquared repulsive branch.

    Continuous at r0^α (both branches are 0); jumps from −2k3(r^α − r0^α) to 0 past r^α.
    """
    return _neighbour_force_ufunc(_as_distance(d_m), params.r0_alpha_m, params.r_alpha_m, params.k1, params.k2_m,
                                  params.k3)


def leader_potential(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Member-leader potential whose −dV/dd is eq. (23), continuous everywhere.

    The paper gives no potential for (23); inside r^α it is (16). Beyond r^α it continues
    from k3(r^α − r0^α)² with the far-field reading: "printed" + k4(d − r^α), "continuous"
    + 2k3(r^α − r0^α)(d − r^α), "linear" + k4(d² − r^α²)/2.
    """
    d = _as_distance(d_m)
    r0, ra = params.r0_alpha_m, params.r_alpha_m
    edge = params.k3 * (ra - r0) ** 2
    if params.far_field == "printed":
        far = edge + params.k4 * (d - ra)
    elif params.far_field == "continuous":
        far = edge + 2.0 * params.k3 * (ra - r0) * (d - ra)
    else:
        far = edge + 0.5 * params.k4 * (d * d - ra * ra)
    spring = params.k3 * (d - r0) ** 2
    return np.where(d < r0, _repulsive_potential(d, params), np.where(d < ra, spring, far))


def _leader_force(d: float, r0: float, ra: float, k1: float, k2: float, k3: float, far_n: float,
                  far_npm: float) -> float:
    if d < r0:
        return _repulsive_force(d, r0, k1, k2)
    if d < ra:
        return -2.0 * k3 * (d - r0)
    return far_n if far_npm == 0.0 else far_npm * d


leader_force_one = njit(cache=True)(_leader_force)
_leader_force_ufunc = _lazy_ufunc(["float64(float64, float64, float64, float64, float64, float64, float64, float64)"],
                                  _leader_force)


def leader_far_field(params: FieldParams) -> tuple[float, float]:
    """Eq. (23) beyond r^α as (constant N, slope N/m): F = constant, or F = slope·d if the slope is not 0."""
    if params.far_field == "printed":
        return -params.k4, 0.0
    if params.far_field == "continuous":
        return -2.0 * params.k3 * (params.r_alpha_m - params.r0_alpha_m), 0.0
    return 0.0, -params.k4


def leader_force(d_m: np.ndarray | float, params: FieldParams) -> np.ndarray:
    """Member-leader force, eq. (23), acting at every distance (eq. 22).

    At and beyond r^α: −k4 ("printed", jumps from −1.2 N to −0.01 N), −2k3(r^α − r0^α)
    ("continuous") or −k4 d ("linear", jumps from −1.2 N to −0.3 N) with Table I values.
    """
    return _leader_force_ufunc(_as_distance(d_m), params.r0_alpha_m, params.r_alpha_m, params.k1, params.k2_m,
                               params.k3, *leader_far_field(params))
