"""The sweeps' scenario variants."""
from __future__ import annotations

import numpy as np

from gcs.study.variants import jittered_swarm


def test_jittered_swarm_is_seeded_and_starts_apart():
    a, b = jittered_swarm(15, seed=3), jittered_swarm(15, seed=3)
    np.testing.assert_array_equal(a.initial_positions_m, b.initial_positions_m)
    assert not np.array_equal(a.initial_positions_m, jittered_swarm(15, seed=4).initial_positions_m)
    p = a.initial_positions_m
    d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(15, 1)]
    assert d.min() > a.field.r_alpha_m  # no member pair in N^α at t = 0
