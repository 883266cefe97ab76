import math

import pytest

import numpy as np

from gcs.environment.live_target import TrackedTarget
from gcs.environment.tracks import Observation, TrackTable


def _obs(x, *, stamp=None, vel=None, ident=7, source="adsb"):
    return Observation(source=source, ident=ident, pos_m=np.array([x, 0.0, 10.0]),
                       vel_mps=None if vel is None else np.array(vel, float), stamp_s=stamp)


def _table(timeout_s=10.0, limit=50.0):
    return TrackTable(max_speed_mps=lambda key: limit, timeout_s=timeout_s)


def test_a_jump_beyond_the_speed_limit_is_dropped_and_counted_and_changes_nothing():
    table = _table()
    assert table.observe(_obs(0.0), 0.0) is None
    assert table.observe(_obs(10.0), 1.0) is None
    before = table.tracks[("adsb", 7)].state_at(1.0)
    assert table.observe(_obs(5000.0), 2.0) == "jump"
    after = table.tracks[("adsb", 7)].state_at(1.0)
    np.testing.assert_array_equal(before[0], after[0])
    assert table.counts.dropped["jump"] == 1 and table.counts.accepted == 2


def test_duplicates_are_dropped_and_a_silent_track_is_extrapolated_then_dropped():
    table = _table(timeout_s=5.0)
    table.observe(_obs(0.0, vel=[4.0, 0, 0]), 0.0)
    assert table.observe(_obs(0.0, vel=[4.0, 0, 0]), 0.005) == "duplicate"  # the same aircraft via a second vehicle
    assert table.observe(_obs(0.0, vel=[4.0, 0, 0]), 0.03) == "duplicate"  # ... and a third, a tick later
    pos, vel = table.tracks[("adsb", 7)].state_at(4.0)
    assert pos[0] == 16.0 and vel[0] == 4.0
    assert table.counts.accepted == 1 and table.counts.dropped["duplicate"] == 2
    assert table.expire(5.0) == []
    gone = table.expire(5.1)
    assert [t.ident for t in gone] == [7] and not table.tracks and table.counts.timed_out == 1
    assert table.observe(_obs(100.0), 6.0) is None  # a new track
    assert table.counts.started == 2 and len(table.seen) == 1


def test_stamped_reports_are_placed_at_their_sample_time():
    table = _table()
    table.observe(_obs(0.0, stamp=500.0, source="global-position"), 10.0)
    table.observe(_obs(1.0, stamp=501.0, source="global-position"), 11.4)  # waited 0.4 s more
    track = table.tracks[("global-position", 7)]
    assert track.last_s == 11.0
    assert track.state_at(11.4)[0][0] == pytest.approx(1.4)


def test_the_target_holds_the_leader_while_lost_and_resumes():
    table = _table()
    target = TrackedTarget(lost_after_s=3.0)
    target.update(0.0, None, np.array([1.0, 2.0, 10.0]))
    assert target.lost and list(target.position_m(0.0)) == [1.0, 2.0, 10.0]
    table.observe(_obs(50.0, vel=[1.0, 0, 0], source="follow-target"), 1.0)
    track = table.tracks[("follow-target", 7)]
    target.update(1.0, track, np.zeros(3))
    assert not target.lost and target.position_m(2.0)[0] == 51.0
    target.update(4.0, track, np.array([9.0, 9.0, 10.0]))
    assert not target.lost  # 3 s old: still extrapolated
    target.update(4.05, track, np.array([9.0, 9.0, 10.0]))
    assert target.lost and list(target.position_m(4.05)) == [9.0, 9.0, 10.0]
    assert list(target.velocity_mps(4.05)) == [0.0, 0.0, 0.0]
    target.update(5.0, track, np.array([10.0, 9.0, 10.0]))
    assert list(target.position_m(5.0)) == [9.0, 9.0, 10.0]  # the hold point stays put
    table.observe(_obs(56.0, vel=[1.0, 0, 0], source="follow-target"), 6.0)
    target.update(6.0, track, np.zeros(3))
    assert not target.lost
    assert target.first_heard_s == 1.0  # the wait for a first report is no loss
    assert target.losses == [[4.05, 6.0]]
    assert math.isclose(target.lost_time_s(10.0), 1.95)
