"""The reproduction's measures of a run: gathered, settled, Fig. 1's shapes."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.paper.flight_analysis import (Track, accompanied_mask, connected_mask, farthest_member, first_steady_time_s,
                                       hexagon_distances_m, settled_time_s)


def _track(pos):
    pos = np.asarray(pos, dtype=float)
    t = np.arange(pos.shape[0], dtype=float)
    return Track(t_s=t, pos_m=pos, target_m=np.zeros((len(t), 3)), obstacles_m=np.zeros((len(t), 0, 3)), leader=0)


def test_gathered_needs_a_connected_chain_to_the_leader():
    # Leader at 0; members 1 and 2 are 20 m apart from each other but 100 m from the leader.
    apart = [[0, 0, 0], [100, 0, 0], [120, 0, 0]]
    chained = [[0, 0, 0], [25, 0, 0], [50, 0, 0]]
    track = _track([apart, chained])
    assert accompanied_mask(track, 30.0).tolist() == [True, True]
    assert connected_mask(track, 30.0).tolist() == [False, True]


def test_settled_needs_the_hold():
    # A pair closing from 40 m to 20 m over 10 s, then still.
    d = np.concatenate((np.linspace(40, 20, 11), np.full(200, 20.0)))
    pos = np.zeros((d.size, 2, 3))
    pos[:, 1, 0] = d
    track = _track(pos)
    assert settled_time_s(track, band_m=1.0, hold_s=100.0) == pytest.approx(10.0)
    assert settled_time_s(track, band_m=1.0, hold_s=500.0) is None
    assert first_steady_time_s(track, band_m=1.0, window_s=100.0) == pytest.approx(10.0)


def test_hexagon_has_twelve_pairs_at_r0():
    d = hexagon_distances_m(20.0)
    assert d.size == 21 and np.isclose(d, 20.0).sum() == 12 and np.isclose(d, 40.0).sum() == 3


def test_farthest_member_and_its_dwell_inside_r_beta():
    # Leader still at 0, member 1 still at 10 m, member 2 flying out along x at 5 m/s 8 m past an obstacle at x = 30 m.
    xs = np.arange(20.0, 51.0, 5.0)
    pos = np.zeros((xs.size, 3, 3))
    pos[:, 1, 0] = 10.0
    pos[:, 2, 0] = xs
    track = _track(pos)
    track = Track(t_s=track.t_s, pos_m=track.pos_m, target_m=track.target_m,
                  obstacles_m=np.tile([[[0.0, 0.0, 0.0], [30.0, 8.0, 0.0]]], (xs.size, 1, 1)), leader=0)
    lost = farthest_member(track, r_beta_m=10.0)
    assert (lost.vehicle, lost.start_m, lost.closest_m, lost.end_m, lost.obstacle_count) == (2, 20.0, 20.0, 50.0, 2)
    assert lost.dwell is not None
    assert (lost.dwell.first_obstacle, lost.dwell.entered_s, lost.dwell.dwell_s) == (1, 1.0, 3.0)
    assert lost.dwell.mean_speed_mps == pytest.approx(5.0) and lost.dwell.leader_mean_speed_mps == 0.0
    assert farthest_member(track, r_beta_m=5.0).dwell is None
