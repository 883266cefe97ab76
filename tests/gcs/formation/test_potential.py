"""Potential fields of section III: F = −dV/dd, continuity and jumps as ERRATA.md reads them."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs.formation.potential import (
    FAR_FIELD_READINGS,
    FieldParams,
    InvalidFieldParams,
    leader_force,
    leader_potential,
    neighbour_force,
    neighbour_potential,
    obstacle_force,
    obstacle_potential,
    target_force,
    target_potential,
)

P = FieldParams()
EPS = 1e-9


def _fields(far_field: str = "printed") -> FieldParams:
    return dataclasses.replace(P, far_field=far_field)


# (name, potential, force, params, breakpoints where V or F is not smooth)
LAWS = [
    ("target", target_potential, target_force, P, (P.r_tau_m,)),
    ("obstacle", obstacle_potential, obstacle_force, P, (P.r_beta_m,)),
    ("neighbour", neighbour_potential, neighbour_force, P, (P.r0_alpha_m, P.r_alpha_m)),
] + [
    (f"leader-{reading}", leader_potential, leader_force, _fields(reading), (P.r0_alpha_m, P.r_alpha_m))
    for reading in FAR_FIELD_READINGS
]


@pytest.mark.parametrize(("name", "potential", "force", "params", "breaks"), LAWS, ids=[law[0] for law in LAWS])
def test_force_is_minus_gradient_of_potential(name, potential, force, params, breaks):
    h = 1e-5
    d = np.linspace(0.01, 120.0, 4001)
    away = np.all([np.abs(d - b) > 10 * h for b in breaks], axis=0)
    d = d[away]
    numeric = -(potential(d + h, params) - potential(d - h, params)) / (2 * h)
    analytic = force(d, params)
    scale = np.maximum(np.abs(analytic), 1.0)
    assert np.max(np.abs(numeric - analytic) / scale) < 1e-6, name


@pytest.mark.parametrize(("name", "potential", "force", "params", "breaks"), LAWS, ids=[law[0] for law in LAWS])
def test_vectorised_shape_and_scalar(name, potential, force, params, breaks):
    d = np.full((4, 5), 12.0)
    assert force(d, params).shape == (4, 5)
    assert potential(d, params).shape == (4, 5)
    assert force(12.0, params).shape == ()
    assert float(force(12.0, params)) == force(d, params)[0, 0]


def test_target_attraction_saturates_continuously_at_r_tau():
    r = P.r_tau_m
    assert target_force(r - EPS, P) == pytest.approx(-P.k_lt)
    assert target_force(r + EPS, P) == pytest.approx(-P.k_lt)
    assert target_force(200.0, P) == -P.k_lt
    assert target_potential(r - EPS, P) == pytest.approx(target_potential(r + EPS, P))
    assert target_force(10.0, P) == pytest.approx(-P.k_lt / r * 10.0)
    assert target_force(0.0, P) == 0.0


def test_obstacle_repulsion_values_and_continuity_at_r_beta():
    # ERRATA.md, eq. 12: 840 N at d = 0, 20.7 N at 10 m, 2.24 N at 20 m, 0.65 N at 25 m.
    assert obstacle_force(0.0, P) == pytest.approx(840.0)
    assert obstacle_force(10.0, P) == pytest.approx(20.74, abs=0.01)
    assert obstacle_force(20.0, P) == pytest.approx(2.24, abs=0.01)
    assert obstacle_force(25.0, P) == pytest.approx(0.65, abs=0.01)
    r = P.r_beta_m
    for f in (obstacle_force, obstacle_potential):
        assert f(r - EPS, P) == pytest.approx(0.0, abs=1e-7)
        assert f(r, P) == 0.0
        assert f(r + EPS, P) == 0.0


def test_neighbour_force_continuous_at_r0_and_jumps_at_r_alpha():
    r0, ra = P.r0_alpha_m, P.r_alpha_m
    for f in (neighbour_force, neighbour_potential):
        assert f(r0 - EPS, P) == pytest.approx(0.0, abs=1e-7)
        assert f(r0 + EPS, P) == pytest.approx(0.0, abs=1e-7)
    # ERRATA.md, eq. 16 and 18: the jump at r^alpha is kept as printed.
    assert neighbour_force(ra, P) == pytest.approx(-1.2)
    assert neighbour_force(ra + EPS, P) == 0.0
    assert neighbour_potential(ra, P) == pytest.approx(6.0)
    assert neighbour_potential(ra + EPS, P) == 0.0


def test_neighbour_repulsion_is_the_unsquared_form():
    # ERRATA.md, eq. 18: F(0) = 12 268 N; stiffness either side of r0 nearly matches.
    assert neighbour_force(0.0, P) == pytest.approx(12268.0, abs=1.0)
    h = 1e-4
    inside = (neighbour_force(P.r0_alpha_m - h, P) - neighbour_force(P.r0_alpha_m - 2 * h, P)) / h
    outside = (neighbour_force(P.r0_alpha_m + 2 * h, P) - neighbour_force(P.r0_alpha_m + h, P)) / h
    assert inside == pytest.approx(-0.111, abs=1e-3)
    assert outside == pytest.approx(-0.12, abs=1e-6)


@pytest.mark.parametrize(("reading", "far_at_r_alpha", "far_at_100"),
                         [("printed", -0.01, -0.01), ("continuous", -1.2, -1.2), ("linear", -0.3, -1.0)])
def test_leader_far_field_readings(reading, far_at_r_alpha, far_at_100):
    params = _fields(reading)
    ra = params.r_alpha_m
    assert leader_force(ra - EPS, params) == pytest.approx(-1.2)
    assert leader_force(ra, params) == pytest.approx(far_at_r_alpha)
    assert leader_force(100.0, params) == pytest.approx(far_at_100)
    # The potential is defined continuous at r^alpha for every reading.
    assert leader_potential(ra - EPS, params) == pytest.approx(leader_potential(ra + EPS, params))
    assert leader_potential(ra, params) == pytest.approx(6.0)
    # Inside r^alpha the leader law is the neighbour law (eq. 23 vs 16-18).
    d = np.linspace(0.0, ra - 1e-6, 50)
    np.testing.assert_array_equal(leader_force(d, params), neighbour_force(d, params))
    for f in (leader_force, leader_potential):
        assert f(params.r0_alpha_m - EPS, params) == pytest.approx(0.0, abs=1e-7)
        assert f(params.r0_alpha_m + EPS, params) == pytest.approx(0.0, abs=1e-7)


def test_field_params_defaults_are_table_one():
    assert (P.r0_alpha_m, P.r_alpha_m, P.r_beta_m, P.r_tau_m) == (20.0, 30.0, 30.0, 50.0)
    assert (P.k_lt, P.k_vt, P.k_vj, P.k_vl, P.k_vo) == (0.5, 0.8, 0.8, 0.6, 0.6)
    assert (P.k_o, P.k_delta_m, P.k1, P.k2_m, P.k3, P.k4, P.mass_kg) == (100.0, 5.0, 50.0, 1.2, 0.06, 0.01, 1.0)
    assert P.far_field == "printed"
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.k_lt = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(FieldParams) if f.name != "far_field"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_field_params_reject_non_positive(name, value):
    with pytest.raises(InvalidFieldParams, match=name) as info:
        FieldParams(**{name: value})
    assert info.value.field == name
    assert isinstance(info.value, ValueError)


def test_field_params_reject_r0_not_below_r_alpha_and_unknown_reading():
    with pytest.raises(ValueError, match="r0_alpha_m"):
        FieldParams(r0_alpha_m=30.0)
    with pytest.raises(ValueError, match="far_field"):
        FieldParams(far_field="quadratic")  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        FieldParams(20.0)  # type: ignore[misc]  # keyword-only
