import dataclasses

import numpy as np
import pytest

from gcs.environment.reports import InvalidReport, observation, observation_from_message
from gcs.environment.tracks import Observation
from gcs.environment.world import LiveWorld
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink
from protocol.frames import GeoPoint
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION, TrackReport, \
    follow_target_message


def _obs(source, ident, x, *, stamp=None, vel=(0.0, 0.0, 0.0)):
    return Observation(source=source, ident=ident, pos_m=np.array([x, 0.0, 10.0]), vel_mps=np.array(vel),
                       stamp_s=stamp)


def test_the_formation_is_never_an_obstacle_and_other_senders_are_not_the_target():
    world = LiveWorld(load_scenario("live-target-turns"), formation_system_ids={1, 2, 3})
    assert world.observe(_obs(SOURCE_GLOBAL_POSITION, 2, 0.0, stamp=1.0), 1.0) == "own"
    assert world.observe(_obs(SOURCE_FOLLOW_TARGET, 200, 60.0, stamp=1.0), 1.0) is None
    assert world.observe(_obs(SOURCE_FOLLOW_TARGET, 77, 0.0, stamp=1.0), 1.0) == "not tracked"
    assert world.observe(_obs(SOURCE_ADSB, 0xABCDEF, 500.0), 1.0) is None
    assert world.observe(_obs(SOURCE_GLOBAL_POSITION, 60, 300.0, stamp=1.0), 1.0) is None
    around = world.surroundings(1.1, np.zeros(3))
    assert around.target_pos_m[0] == pytest.approx(60.0)
    # Obstacles: the aircraft with the traffic radius, the other vehicle with the field's r^beta.
    assert sorted(around.obstacle_pos_m[:, 0].tolist()) == [300.0, 500.0]
    radius = dict(zip(around.obstacle_pos_m[:, 0].tolist(), around.obstacle_radius_m.tolist()))
    assert radius == {500.0: 150.0, 300.0: world.scenario.field.r_beta_m}
    assert world.summary(1.1)["reports_ignored"] == 1


def test_obstacles_come_and_go_and_their_closest_approach_is_kept():
    world = LiveWorld(load_scenario("paper-three-continuous"))
    assert world.surroundings(0.0, np.zeros(3)).obstacle_pos_m.shape == (2, 3)  # the scenario's own
    world.observe(_obs(SOURCE_ADSB, 1, 100.0, vel=(-5.0, 0.0, 0.0)), 0.0)
    around = world.surroundings(2.0, np.zeros(3))
    assert around.obstacle_pos_m.shape == (3, 3) and around.obstacle_vel_mps[2, 0] == -5.0
    world.note_fleet(2.0, np.array([[0.0, 0.0, 10.0]] * 3), np.ones(3, dtype=bool))
    assert world.summary(2.0)["closest_approach_m"] == {"adsb:1": 90.0}
    assert world.surroundings(11.0, np.zeros(3)).obstacle_pos_m.shape == (2, 3)  # timed out after 10 s
    assert world.summary(11.0)["tracks_timed_out"] == 1


def test_absurd_messages_are_refused_with_one_line():
    origin = GeoPoint(53.567, 10.106, 10.0)
    good = TrackReport.from_enu(source=SOURCE_FOLLOW_TARGET, ident=200, pos_enu_m=np.array([10.0, 20.0, 5.0]),
                                vel_enu_mps=np.array([1.0, 0.0, 0.0]), origin=origin, sample_time_s=2.0)
    obs = observation(good, origin)
    np.testing.assert_allclose(obs.pos_m, [10.0, 20.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(obs.vel_mps, [1.0, 0.0, 0.0], atol=1e-9)
    for bad in (dataclasses.replace(good, lat_deg=95.0), dataclasses.replace(good, alt_amsl_m=float("nan"))):
        with pytest.raises(InvalidReport) as info:
            observation(bad, origin)
        assert "\n" not in str(info.value)
    mav = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
    msg = mav.decode(bytearray(follow_target_message(mav, good, timestamp_ms=2000).pack(mav)))
    assert observation_from_message(msg, origin).stamp_s == 2.0
    assert observation_from_message(mav.decode(bytearray(mav.heartbeat_encode(2, 3, 0, 0, 0).pack(mav))), origin) is None
