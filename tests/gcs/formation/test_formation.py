"""The fleet laws (13) and (24): vectorised code against a plain per-vehicle implementation."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gcs.formation.law as formation
from gcs.formation.law import formation_forces, neighbour_pairs
from gcs.formation.potential import FieldParams, leader_force, neighbour_force, obstacle_force, target_force

P = FieldParams()


def reference_forces(pos, vel, *, leader, active, target_pos, target_vel, obs_pos, obs_vel, params, planar=False):
    """Eq. (13) and (24) written out one vehicle and one term at a time."""
    n = len(pos)
    out = np.zeros((n, 3))
    for i in range(n):
        if not active[i]:
            continue
        u = np.zeros(3)
        for o in range(len(obs_pos)):
            d = np.linalg.norm(pos[i] - obs_pos[o])
            if d <= params.r_beta_m:
                u += float(obstacle_force(d, params)) * (pos[i] - obs_pos[o]) / d
                u -= params.k_vo * (vel[i] - obs_vel[o])
        if i == leader:
            d = np.linalg.norm(pos[i] - target_pos)
            u += float(target_force(d, params)) * (pos[i] - target_pos) / d
            u -= params.k_vt * (vel[i] - target_vel)
        else:
            for j in range(n):
                if j in (i, leader) or not active[j]:
                    continue
                d = np.linalg.norm(pos[i] - pos[j])
                if d <= params.r_alpha_m:
                    u += float(neighbour_force(d, params)) * (pos[i] - pos[j]) / d
                    u -= params.k_vj * (vel[i] - vel[j])
            if active[leader]:
                d = np.linalg.norm(pos[i] - pos[leader])
                u += float(leader_force(d, params)) * (pos[i] - pos[leader]) / d
                u -= params.k_vl * (vel[i] - vel[leader])
        out[i] = u
    if planar:
        out[:, 2] = 0.0
    return out


def random_case(rng, n, m, *, spread=60.0, inactive=0.0):
    pos = rng.uniform(-spread, spread, (n, 3))
    pos[:, 2] = rng.uniform(5, 15, n)
    return dict(
        pos=pos, vel=rng.normal(0, 1, (n, 3)), leader=int(rng.integers(n)),
        active=rng.random(n) >= inactive,
        target_pos=rng.uniform(-100, 100, 3), target_vel=rng.normal(0, 0.5, 3),
        obs_pos=rng.uniform(-spread, spread, (m, 3)), obs_vel=rng.normal(0, 0.3, (m, 3)),
    )


def vectorised(case, params=P, planar=False):
    return formation_forces(case["pos"], case["vel"], leader=case["leader"], active=case["active"],
                            target_pos_m=case["target_pos"], target_vel_mps=case["target_vel"],
                            obstacle_pos_m=case["obs_pos"], obstacle_vel_mps=case["obs_vel"],
                            params=params, planar=planar)


@pytest.mark.parametrize("far_field", ["printed", "continuous", "linear"])
@pytest.mark.parametrize("seed", range(6))
def test_vectorised_law_equals_per_vehicle_reference(seed, far_field):
    rng = np.random.default_rng(seed)
    params = dataclasses.replace(P, far_field=far_field)
    case = random_case(rng, n=int(rng.integers(2, 14)), m=int(rng.integers(0, 4)), inactive=0.2)
    expected = reference_forces(case["pos"], case["vel"], leader=case["leader"], active=case["active"],
                                target_pos=case["target_pos"], target_vel=case["target_vel"],
                                obs_pos=case["obs_pos"], obs_vel=case["obs_vel"], params=params)
    np.testing.assert_allclose(vectorised(case, params), expected, rtol=1e-12, atol=1e-12)


def test_planar_projects_every_force_onto_xy():
    case = random_case(np.random.default_rng(11), n=8, m=2)
    full = vectorised(case)
    flat = vectorised(case, planar=True)
    assert np.all(flat[:, 2] == 0.0)
    np.testing.assert_array_equal(flat[:, :2], full[:, :2])


def test_leader_feels_only_target_and_obstacles():
    case = random_case(np.random.default_rng(3), n=6, m=1)
    before = vectorised(case)[case["leader"]]
    others = np.arange(6) != case["leader"]
    case["pos"][others] += 5.0
    case["vel"][others] *= -3.0
    np.testing.assert_array_equal(vectorised(case)[case["leader"]], before)


def test_damping_opposes_relative_velocity():
    # A member at the equilibrium distance r0 from the leader, moving away from it.
    pos = np.array([[0.0, 0.0, 10.0], [20.0, 0.0, 10.0]])
    vel = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    u = formation_forces(pos, vel, leader=0, active=np.ones(2, bool), target_pos_m=pos[0],
                         target_vel_mps=np.zeros(3), obstacle_pos_m=np.empty((0, 3)),
                         obstacle_vel_mps=np.empty((0, 3)), params=P)
    np.testing.assert_allclose(u[1], [-P.k_vl, 0.0, 0.0])
    np.testing.assert_allclose(u[0], 0.0)


def test_inactive_vehicles_are_excluded_everywhere():
    rng = np.random.default_rng(5)
    case = random_case(rng, n=9, m=2, spread=25.0)
    case["leader"] = 0
    lost = 4
    case["active"] = np.ones(9, bool)
    case["active"][lost] = False
    with_lost = vectorised(case)
    assert np.all(with_lost[lost] == 0.0)
    keep = np.arange(9) != lost
    without = dict(case, pos=case["pos"][keep], vel=case["vel"][keep], active=np.ones(8, bool))
    np.testing.assert_allclose(with_lost[keep], vectorised(without), rtol=1e-12, atol=1e-12)


def test_inactive_leader_leaves_members_with_neighbours_and_obstacles():
    case = random_case(np.random.default_rng(8), n=6, m=1, spread=20.0)
    case["active"] = np.ones(6, bool)
    case["active"][case["leader"]] = False
    expected = reference_forces(case["pos"], case["vel"], leader=case["leader"], active=case["active"],
                                target_pos=case["target_pos"], target_vel=case["target_vel"],
                                obs_pos=case["obs_pos"], obs_vel=case["obs_vel"], params=P)
    got = vectorised(case)
    assert np.all(got[case["leader"]] == 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_no_active_vehicle_gives_zero():
    case = random_case(np.random.default_rng(1), n=4, m=1)
    case["active"] = np.zeros(4, bool)
    assert np.all(vectorised(case) == 0.0)


def test_coincident_points_are_finite_with_limit_values_and_fallback_direction():
    z = 10.0
    pos = np.array([
        [0.0, 0.0, z],     # leader, on the target
        [50.0, 50.0, z],   # member 1 and 2 at one point
        [50.0, 50.0, z],
        [0.0, 0.0, z],     # member 3 on the leader
        [90.0, 0.0, z],    # member 4 on the obstacle
    ])
    vel = np.zeros_like(pos)
    u = formation_forces(pos, vel, leader=0, active=np.ones(5, bool), target_pos_m=pos[0],
                         target_vel_mps=np.zeros(3), obstacle_pos_m=pos[4:5], obstacle_vel_mps=np.zeros((1, 3)),
                         params=P)
    assert np.isfinite(u).all()
    np.testing.assert_array_equal(u[0], 0.0)  # F_t(0) = 0
    f0 = float(neighbour_force(0.0, P))
    # Members 1 and 2: +x on the lower index, −x on the higher; the same leader pull on both.
    np.testing.assert_allclose(u[1] - u[2], [2 * f0, 0.0, 0.0])
    # Member 3 sits on the leader (index 0 < 3): pushed along −x by F(0) of eq. (23).
    leader_far = np.linalg.norm(pos[3] - pos[1])
    assert leader_far > P.r_alpha_m
    assert u[3][0] == pytest.approx(-float(neighbour_force(0.0, P)))
    # Member 4 on the obstacle: +x by F_o(0) = 840 N, plus the leader pull (−x, 0.01 N).
    assert u[4][0] == pytest.approx(float(obstacle_force(0.0, P)) - P.k4)


def test_dense_and_kdtree_neighbour_pairs_agree():
    rng = np.random.default_rng(2)
    for _ in range(20):
        n = int(rng.integers(2, 80))
        pos = rng.uniform(-60, 60, (n, 3))
        eligible = rng.random(n) > 0.2
        dense = neighbour_pairs(pos, eligible, 30.0, use_kdtree=False)
        tree = neighbour_pairs(pos, eligible, 30.0, use_kdtree=True)
        np.testing.assert_array_equal(dense, tree)
        assert np.all(dense[:, 0] < dense[:, 1])
        assert eligible[dense].all()


def test_pairs_at_exactly_r_alpha_are_neighbours_on_both_paths():
    # A lattice with spacing exactly r^alpha, as p1-p3 of the 7-robot case start.
    grid = np.array([[x, y, 10.0] for x in range(0, 151, 30) for y in range(0, 151, 30)], dtype=float)
    grid = grid + np.array([0.1, 0.3, 0.0])  # inexact binary coordinates
    eligible = np.ones(len(grid), bool)
    dense = neighbour_pairs(grid, eligible, 30.0, use_kdtree=False)
    tree = neighbour_pairs(grid, eligible, 30.0, use_kdtree=True)
    np.testing.assert_array_equal(dense, tree)


def test_large_fleet_uses_kdtree_path_with_identical_forces(monkeypatch):
    rng = np.random.default_rng(4)
    n = formation.KDTREE_MIN_VEHICLES + 40
    case = random_case(rng, n=n, m=3, spread=150.0, inactive=0.1)
    auto = vectorised(case)
    monkeypatch.setattr(formation, "KDTREE_MIN_VEHICLES", 10 ** 9)
    dense = vectorised(case)
    np.testing.assert_array_equal(auto, dense)
    monkeypatch.setattr(formation, "KDTREE_MIN_VEHICLES", 0)
    small = random_case(rng, n=12, m=1, spread=30.0)
    tree_small = vectorised(small)
    monkeypatch.setattr(formation, "KDTREE_MIN_VEHICLES", 10 ** 9)
    np.testing.assert_array_equal(tree_small, vectorised(small))


def test_bad_shapes_raise():
    pos = np.zeros((3, 3))
    with pytest.raises(ValueError, match="active"):
        formation_forces(pos, pos, leader=0, active=np.ones(2, bool), target_pos_m=np.zeros(3),
                         target_vel_mps=np.zeros(3), obstacle_pos_m=np.empty((0, 3)),
                         obstacle_vel_mps=np.empty((0, 3)), params=P)
    with pytest.raises(ValueError, match="leader"):
        formation_forces(pos, pos, leader=3, active=np.ones(3, bool), target_pos_m=np.zeros(3),
                         target_vel_mps=np.zeros(3), obstacle_pos_m=np.empty((0, 3)),
                         obstacle_vel_mps=np.empty((0, 3)), params=P)
