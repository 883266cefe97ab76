"""Reference point masses: exact constant-acceleration steps, the leash, planar mode."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.formation.reference import DEFAULT_LEASH_M, ReferenceConfig, ReferenceIntegrator


def test_constant_force_is_integrated_exactly():
    mass = 2.0
    integrator = ReferenceIntegrator(ReferenceConfig(mass_kg=mass, leash_m=1e6))
    p0 = np.array([[0.0, 0.0, 0.0], [10.0, -5.0, 3.0]])
    v0 = np.array([[1.0, 0.0, -0.5], [0.0, 2.0, 0.0]])
    force = np.array([[0.4, -0.2, 1.0], [-1.0, 0.0, 0.3]])
    integrator.reset(p0, v0)
    dt, steps = 0.05, 400
    for _ in range(steps):
        sp = integrator.step(force, integrator.pos_m, dt)  # a perfect tracker
    t = dt * steps
    acc = force / mass
    np.testing.assert_allclose(sp.pos_m, p0 + v0 * t + 0.5 * acc * t * t, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sp.vel_mps, v0 + acc * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(sp.acc_mps2, acc)


def test_the_acceleration_sent_is_bounded_but_the_reference_follows_the_full_force():
    integrator = ReferenceIntegrator(ReferenceConfig(mass_kg=1.0, leash_m=1e6, max_feedforward_mps2=20.0))
    integrator.reset(np.zeros((2, 3)), np.zeros((2, 3)))
    force = np.array([[300.0, 400.0, 0.0], [3.0, 4.0, 0.0]])  # 500 m/s² (a repulsion at close range), 5 m/s²
    sp = integrator.step(force, integrator.pos_m, 0.1)
    np.testing.assert_allclose(sp.acc_mps2, [[12.0, 16.0, 0.0], [3.0, 4.0, 0.0]])
    np.testing.assert_allclose(sp.vel_mps, force * 0.1)


def test_setpoints_are_copies():
    integrator = ReferenceIntegrator()
    integrator.reset(np.zeros((1, 3)), np.zeros((1, 3)))
    sp = integrator.step(np.ones((1, 3)), np.zeros((1, 3)), 0.1)
    sp.pos_m[:] = 99.0
    assert np.all(integrator.pos_m < 1.0)


def test_leash_holds_reference_near_a_stuck_vehicle():
    integrator = ReferenceIntegrator(ReferenceConfig(leash_m=5.0))
    stuck = np.array([[3.0, 4.0, 10.0]])
    integrator.reset(stuck, np.zeros((1, 3)))
    for _ in range(2000):
        sp = integrator.step(np.array([[1.0, 0.0, 0.0]]), stuck, 0.05)
    assert np.linalg.norm(sp.pos_m - stuck) == pytest.approx(5.0)
    np.testing.assert_allclose(sp.pos_m, [[8.0, 4.0, 10.0]])
    # The outward velocity is removed: no wind-up however long the vehicle is stuck.
    np.testing.assert_array_equal(sp.vel_mps, 0.0)
    np.testing.assert_array_equal(sp.acc_mps2, [[1.0, 0.0, 0.0]])


def test_leash_keeps_inward_and_tangential_velocity():
    integrator = ReferenceIntegrator(ReferenceConfig(leash_m=DEFAULT_LEASH_M))
    integrator.reset(np.array([[6.0, 0.0, 0.0]]), np.array([[-1.0, 2.0, 0.0]]))
    sp = integrator.step(np.zeros((1, 3)), np.zeros((1, 3)), 0.1)
    assert np.linalg.norm(sp.pos_m) == pytest.approx(5.0)
    np.testing.assert_allclose(sp.vel_mps, [[-1.0, 2.0, 0.0]])


def test_planar_mode_holds_altitude_and_measures_leash_horizontally():
    integrator = ReferenceIntegrator(ReferenceConfig(planar=True, z_d_m=10.0, leash_m=5.0))
    integrator.reset(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 3.0]]))
    np.testing.assert_array_equal(integrator.pos_m, [[0.0, 0.0, 10.0]])
    for _ in range(20):
        sp = integrator.step(np.array([[0.5, 0.0, 7.0]]), np.array([[0.0, 0.0, 0.0]]), 0.05)
    assert sp.pos_m[0, 2] == 10.0
    assert sp.vel_mps[0, 2] == 0.0
    assert sp.acc_mps2[0, 2] == 0.0
    # 10 m below the reference, 0.25 m beside it: inside the leash.
    np.testing.assert_allclose(sp.pos_m[0, 0], 0.5 * 0.5 * 1.0 ** 2)


def test_inactive_rows_are_held_at_rest():
    integrator = ReferenceIntegrator()
    integrator.reset(np.zeros((2, 3)), np.array([[1.0, 0, 0], [1.0, 0, 0]]))
    sp = integrator.step(np.ones((2, 3)), np.zeros((2, 3)), 0.1, active=np.array([True, False]))
    np.testing.assert_array_equal(sp.pos_m[1], 0.0)
    np.testing.assert_array_equal(sp.vel_mps[1], 0.0)
    np.testing.assert_array_equal(sp.acc_mps2[1], 0.0)
    assert sp.pos_m[0, 0] > 0.1


def test_bad_input_raises():
    integrator = ReferenceIntegrator()
    integrator.reset(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="force_n"):
        integrator.step(np.zeros((3, 3)), np.zeros((2, 3)), 0.05)
    with pytest.raises(ValueError, match="dt_s"):
        integrator.step(np.zeros((2, 3)), np.zeros((2, 3)), 0.0)
    with pytest.raises(ValueError, match="pos_m"):
        integrator.reset(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="leash_m"):
        ReferenceConfig(leash_m=0.0)
