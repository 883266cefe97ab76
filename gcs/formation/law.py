"""The total control laws of the leader, eq. (13), and of the members, eq. (24). Pure numpy.

For the whole fleet at once, from positions and velocities in the fleet frame (ENU, m):

* the leader l feels the target (6)-(9) and the obstacles in N_l^β (10)-(12), nothing else
  (eq. 3);
* a member i feels its neighbours in N_i^α (2), (15)-(18), from which the leader is
  excluded, the obstacles in N_i^β (19)-(21), and the leader at every distance (22)-(23).

Every damping term opposes the velocity relative to the other body, −k (v_i − v_other), and
is counted once per body in the set (ERRATA.md, eq. 10, 15, 20, 22).

Inactive (lost) vehicles get zero force and belong to no neighbour set. If the leader is
inactive the members lose (22) and keep only neighbours and obstacles: the leader's state
is unknown, so no force can be computed from it.

Neighbour sets are recomputed on every call, from dense pairwise distances for small fleets
and from a KD-tree from :data:`KDTREE_MIN_VEHICLES` eligible members on; both give the same
pairs.

Speed: the interactions are evaluated and summed in one numba-compiled loop that calls the
scalar force laws of :mod:`gcs.formation.potential`; with a handful of vehicles a tick is then a few
tens of µs instead of hundreds spent in numpy's per-call overhead. The loop sums each
vehicle's pushes in the order the interaction list gives them, so the forces do not depend
on the path (dense or KD-tree) that found the pairs.

Coincident points (d = 0): the force takes its limit value as d → 0⁺ (the potential module
evaluates its formulas at 0) along a fixed fallback direction instead of the undefined n:
+x (east) on a vehicle that sits on the target or on an obstacle, and for two vehicles i < j
at one point (a member on the leader included) +x on i and −x on j, so a pair force stays
antisymmetric. The damping terms are unaffected.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from gcs.formation.potential import (FieldParams, leader_far_field, leader_force_one, neighbour_force_one, obstacle_force_one,
                           target_force_one)

# The compiled dense loop costs N² time; a KD-tree (N log N) pays off from about this many vehicles.
KDTREE_MIN_VEHICLES = 512
# The KD-tree is queried slightly wider, then filtered with the dense distance formula,
# so both paths decide d ≤ r^α on bit-identical numbers.
_KDTREE_RADIUS_MARGIN = 1e-9


def _norm(diff: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (3), the arithmetic of :func:`_distance`."""
    return np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2])


@njit(cache=True)
def _distance(p: np.ndarray, a: int, b: int) -> float:
    dx, dy, dz = p[a, 0] - p[b, 0], p[a, 1] - p[b, 1], p[a, 2] - p[b, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _dense_pairs(pos: np.ndarray, candidates: np.ndarray, radius_m: float) -> np.ndarray:
    """Every (candidates[a], candidates[b]), a < b, within ``radius_m``, in lexicographic order."""
    k = candidates.size
    out = np.empty((k * (k - 1) // 2, 2), dtype=np.intp)
    count = 0
    for a in range(k):
        for b in range(a + 1, k):
            if _distance(pos, candidates[a], candidates[b]) <= radius_m:
                out[count, 0] = candidates[a]
                out[count, 1] = candidates[b]
                count += 1
    return out[:count].copy()


def neighbour_pairs(pos_m: np.ndarray, eligible: np.ndarray, radius_m: float, *,
                    use_kdtree: bool | None = None) -> np.ndarray:
    """Pairs (i, j), i < j, of eligible vehicles with ‖p_i − p_j‖ ≤ radius_m, eq. (2).

    Args:
        pos_m: positions (N, 3), m.
        eligible: (N,) bool, the vehicles that may be neighbours.
        radius_m: r^α, m.
        use_kdtree: force the KD-tree (True) or dense (False) path; None chooses by
            :data:`KDTREE_MIN_VEHICLES`.

    Returns:
        (K, 2) int array of fleet indices, sorted lexicographically.
    """
    pos = np.ascontiguousarray(pos_m, dtype=float)
    candidates = np.flatnonzero(eligible)
    k = candidates.size
    if k < 2:
        return np.empty((0, 2), dtype=np.intp)
    if use_kdtree is None:
        use_kdtree = k >= KDTREE_MIN_VEHICLES
    if not use_kdtree:
        return _dense_pairs(pos, candidates, float(radius_m))
    from scipy.spatial import cKDTree  # here: only fleets of KDTREE_MIN_VEHICLES need it, 0.1 s of import
    sub = pos[candidates]
    local = cKDTree(sub).query_pairs(radius_m * (1.0 + _KDTREE_RADIUS_MARGIN), output_type="ndarray")
    local = np.sort(local.astype(np.intp), axis=1)
    local = local[np.lexsort((local[:, 1], local[:, 0]))]
    a, b = local[:, 0], local[:, 1]
    keep = _norm(sub[a] - sub[b]) <= radius_m
    pairs = np.empty((int(keep.sum()), 2), dtype=np.intp)
    pairs[:, 0] = candidates[a[keep]]
    pairs[:, 1] = candidates[b[keep]]
    return pairs


@lru_cache(maxsize=64)
def _fixed_interactions(n: int, leader: int, obstacles: int, active: bytes
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int, int]]:
    """The interactions that do not depend on positions, for one activity pattern.

    Bodies are the vehicles 0..N-1, the target N and the obstacles N+1..N+M. Returns the
    receivers, the sources, the members eligible as neighbours, and the block sizes
    (leader <- target, member <- leader, vehicle <- obstacle).
    """
    live = np.frombuffer(active, dtype=bool)
    idx = np.flatnonzero(live)
    members = idx[idx != leader]
    lead = np.array([leader] if live[leader] else [], dtype=np.intp)
    followers = members if lead.size else np.empty(0, dtype=np.intp)
    receivers = np.concatenate((lead, followers, np.repeat(idx, obstacles)))
    sources = np.concatenate((np.full(lead.size, n), np.full(followers.size, leader),
                              np.tile(np.arange(n + 1, n + 1 + obstacles), idx.size)))
    eligible = np.zeros(n, dtype=bool)
    eligible[members] = True
    for array in (receivers, sources, eligible):
        array.setflags(write=False)
    return receivers, sources, eligible, (lead.size, followers.size, idx.size * obstacles)


def formation_forces(pos_m: np.ndarray, vel_mps: np.ndarray, *, leader: int, active: np.ndarray,
                     target_pos_m: np.ndarray, target_vel_mps: np.ndarray,
                     obstacle_pos_m: np.ndarray, obstacle_vel_mps: np.ndarray,
                     params: FieldParams, planar: bool = False,
                     obstacle_radius_m: np.ndarray | None = None) -> np.ndarray:
    """Control forces u (N, 3), newtons: eq. (13) for the leader, (24) for the members.

    Args:
        pos_m, vel_mps: fleet positions and velocities (N, 3), m and m/s.
        leader: index of the leader l.
        active: (N,) bool; inactive vehicles get zero force and are nobody's neighbour.
        target_pos_m, target_vel_mps: target position and velocity (3,), m and m/s.
        obstacle_pos_m, obstacle_vel_mps: obstacles (M, 3), m and m/s; M may be 0.
        params: the potential-field constants.
        planar: project every force onto the xy plane (flight in the plane z = z_d).
        obstacle_radius_m: each obstacle's r^β (M,), m, in (10)-(12), (19)-(21); None: ``params.r_beta_m``
            for all (live traffic needs a wider one than the paper's 30 m, :mod:`gcs.environment.world`).
    """
    pos = np.asarray(pos_m, dtype=float)
    vel = np.asarray(vel_mps, dtype=float)
    active = np.asarray(active, dtype=bool)
    n = pos.shape[0]
    if pos.shape != (n, 3) or vel.shape != (n, 3) or active.shape != (n,):
        raise ValueError(f"pos_m and vel_mps must be (N, 3) and active (N,), got "
                         f"{pos.shape}, {vel.shape}, {active.shape}")
    if not 0 <= leader < n:
        raise ValueError(f"leader index {leader} out of range for {n} vehicles")
    obs_pos = np.asarray(obstacle_pos_m, dtype=float).reshape(-1, 3)
    obs_vel = np.asarray(obstacle_vel_mps, dtype=float).reshape(-1, 3)
    if obs_pos.shape != obs_vel.shape:
        raise ValueError(f"obstacle positions {obs_pos.shape} and velocities {obs_vel.shape} differ")
    if obstacle_radius_m is None:
        obs_radius = np.full(obs_pos.shape[0], params.r_beta_m)
    else:
        obs_radius = np.asarray(obstacle_radius_m, dtype=float).reshape(-1)
        if obs_radius.shape != (obs_pos.shape[0],):
            raise ValueError(f"obstacle_radius_m must be ({obs_pos.shape[0]},), got {obs_radius.shape}")

    # Every interaction is a (receiver, source) pair of bodies: the vehicles 0..N-1, the
    # target N and the obstacles N+1..N+M, in four blocks, one per law: leader <- target
    # (6)-(9), member <- leader (22)-(23), vehicle <- obstacle (10)-(12), (19)-(21), and
    # member <-> neighbour (15)-(18), each pair (i, j) once as i <- j, then once as j <- i.
    body_pos = np.concatenate((pos, np.reshape(target_pos_m, (1, 3)), obs_pos))
    body_vel = np.concatenate((vel, np.reshape(target_vel_mps, (1, 3)), obs_vel))
    fixed_receivers, fixed_sources, eligible, sizes = _fixed_interactions(
        n, leader, obs_pos.shape[0], active.tobytes())
    pairs = neighbour_pairs(pos, eligible, params.r_alpha_m)
    force = np.zeros((n, 3))
    p = params
    _accumulate(body_pos, body_vel, fixed_receivers, fixed_sources, sizes[0], sizes[1], pairs, force,
                p.k_lt, p.r_tau_m, p.k_vt, p.k_vl, p.k_o, obs_radius, n + 1, p.k_delta_m, p.k_vo, p.k_vj,
                p.r0_alpha_m, p.r_alpha_m, p.k1, p.k2_m, p.k3, *leader_far_field(p))
    if planar:
        force[:, 2] = 0.0
    return force


@njit(cache=True)
def _accumulate(body_pos, body_vel, receivers, sources, to_target, to_leader, pairs, force,
                k_lt, r_tau, k_vt, k_vl, k_o, r_beta, first_obstacle, k_delta, k_vo, k_vj,
                r0, ra, k1, k2, k3, far_n, far_npm) -> None:
    """Add every interaction's push F(d)·n − k_v (v_r − v_s) to ``force``, in list order; obstacle
    body ``first_obstacle + m`` has the radius ``r_beta[m]``."""
    fixed = receivers.size
    total = fixed + 2 * pairs.shape[0]
    for k in range(total):
        if k < fixed:
            r, s = receivers[k], sources[k]
        elif k < fixed + pairs.shape[0]:
            r, s = pairs[k - fixed, 0], pairs[k - fixed, 1]
        else:
            r, s = pairs[k - fixed - pairs.shape[0], 1], pairs[k - fixed - pairs.shape[0], 0]
        d = _distance(body_pos, r, s)
        if k < to_target:
            magnitude, damping = target_force_one(d, k_lt, r_tau), k_vt
        elif k < to_target + to_leader:
            magnitude, damping = leader_force_one(d, r0, ra, k1, k2, k3, far_n, far_npm), k_vl
        elif k < fixed:
            # The obstacle damping acts only on obstacles in N^beta (eq. 10, 20).
            radius = r_beta[s - first_obstacle]
            magnitude, damping = obstacle_force_one(d, k_o, radius, k_delta), k_vo if d <= radius else 0.0
        else:
            magnitude, damping = neighbour_force_one(d, r0, ra, k1, k2, k3), k_vj
        for axis in range(3):
            diff = body_pos[r, axis] - body_pos[s, axis]
            if d != 0.0:
                unit = diff / d
            else:  # coincident: the fixed fallback direction of the module docstring
                unit = (1.0 if r < s else -1.0) if axis == 0 else diff
            force[r, axis] += magnitude * unit - damping * (body_vel[r, axis] - body_vel[s, axis])
