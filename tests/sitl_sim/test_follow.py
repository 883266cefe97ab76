"""PX4 Follow-Me (AUTO.FOLLOW_TARGET) and ArduCopter Follow (mode 23) on the autopilot, without sockets.

The vehicle is the kinematic stand-in of :mod:`tests.sitl_sim.test_autopilot` (at most 5 m/s);
target reports arrive as the endpoint hands them over (:class:`sitl_sim.follow.TargetFix`).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import ardupilot, px4
from sitl_sim.autopilot import ACCEPTED
from sitl_sim.follow import FOLLOW_TARGET, GLOBAL_POSITION, TargetFix
from tests.sitl_sim.test_autopilot import GCS, Z_M, Flight, _above_home, _airborne

TARGET_SYSID = 7
REPORT_EVERY_S = 0.2


class Target:
    """A target moving at ``vel`` from ``pos0`` (fleet ENU), reporting every REPORT_EVERY_S."""

    def __init__(self, pos0: np.ndarray, vel: np.ndarray, *, source: str = FOLLOW_TARGET,
                 heading_rad: float | None = None, sender: int = TARGET_SYSID) -> None:
        self.pos0, self.vel, self.source, self.heading_rad, self.sender = pos0, vel, source, heading_rad, sender
        self.t0: float | None = None

    def position(self, t: float) -> np.ndarray:
        assert self.t0 is not None
        return self.pos0 + self.vel * (t - self.t0)

    def report(self, flight: Flight) -> None:
        if self.t0 is None:
            self.t0 = flight.t
        fix = TargetFix(pos_enu_m=self.position(flight.t), vel_enu_mps=self.vel.copy(), heading_rad=self.heading_rad,
                        received_s=flight.t, source=self.source)
        flight.ap.hear_target(fix, self.sender)


def fly(flight: Flight, seconds: float, target: Target | None, *, silent_after_s: float = math.inf) -> None:
    end, start = flight.t + seconds, flight.t
    next_report = next_beat = flight.t
    while flight.t < end - 1e-9:
        if flight.t >= next_beat - 1e-9:  # the GCS is there: no GCS failsafe
            flight.ap.heard_heartbeat(GCS)
            next_beat += 1.0
        if target is not None and flight.t >= next_report - 1e-9 and flight.t - start < silent_after_s:
            target.report(flight)
            next_report += REPORT_EVERY_S
        flight.step()


def horizontal(v: np.ndarray) -> np.ndarray:
    return np.asarray(v)[:2]


# ----- PX4 -----

def test_px4_follow_without_a_target_holds_where_it_is():
    flight = _airborne("px4")
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    start = flight.pos.copy()
    fly(flight, 5.0, None)
    np.testing.assert_allclose(flight.pos, start, atol=0.05)


def test_px4_follows_a_still_target_from_behind_its_northward_course_at_its_distance_and_height():
    flight = _airborne("px4")
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    target = Target(_above_home(20.0, 10.0, 0.0), np.zeros(3))
    fly(flight, 30.0, target)
    # The course starts at 0 (north) and a still target never turns it: behind it (180°) is south.
    np.testing.assert_allclose(flight.pos, target.position(flight.t) + [0.0, -8.0, 8.0], atol=0.1)


@pytest.mark.parametrize("angle_deg, side", [(180.0, [-8.0, 0.0]), (90.0, [0.0, -8.0]), (0.0, [8.0, 0.0])])
def test_px4_ends_at_the_follow_angle_of_the_targets_course(angle_deg, side):
    flight = _airborne("px4")
    flight.ap.params.set("FLW_TGT_FA", angle_deg)
    flight.ap.params.set("FLW_TGT_DST", 8.0)
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    target = Target(_above_home(0.0, 0.0, 0.0), np.array([2.0, 0.0, 0.0]))  # east at 2 m/s
    fly(flight, 40.0, target)
    offset = flight.pos - target.position(flight.t)
    np.testing.assert_allclose(horizontal(offset), side, atol=0.5)
    assert offset[2] == pytest.approx(8.0, abs=0.1)
    yaw = flight.ap._hold_yaw  # facing the target
    assert [math.cos(yaw), math.sin(yaw)] == pytest.approx([-side[0] / 8.0, -side[1] / 8.0], abs=0.05)


def test_px4_follow_height_above_home_climbs_first():
    flight = _airborne("px4")
    flight.ap.params.set("FLW_TGT_HT", 40.0)  # 30 m above where it hovers: more than 3 m, climbs in place first
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    start = flight.pos.copy()
    target = Target(_above_home(40.0, 0.0, 0.0), np.zeros(3))
    fly(flight, 4.0, target)
    np.testing.assert_allclose(horizontal(flight.pos), horizontal(start), atol=0.05)
    assert flight.pos[2] > start[2] + 15.0
    fly(flight, 30.0, target)
    np.testing.assert_allclose(flight.pos, _above_home(40.0, -8.0, 40.0), atol=0.1)


def test_px4_a_silent_target_is_lost_after_3_s_and_the_vehicle_holds():
    flight = _airborne("px4")
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    target = Target(_above_home(), np.array([1.5, 0.0, 0.0]))
    fly(flight, 20.0, target, silent_after_s=10.0)
    stopped = flight.pos.copy()
    fly(flight, 10.0, None)
    np.testing.assert_allclose(flight.pos, stopped, atol=0.05)
    # The last report was at 9.8 s; dead reckoning carried the target 3 s on before it was lost.
    assert stopped[0] > target.position(9.8)[0] + 2.0


def test_px4_ignores_global_position_int_and_reports_before_the_mode():
    flight = _airborne("px4")
    before = Target(_above_home(30.0, 0.0, 0.0), np.zeros(3))
    fly(flight, 1.0, before)  # heard in OFFBOARD: PX4's follow task does not exist yet
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    start = flight.pos.copy()
    fly(flight, 5.0, Target(_above_home(30.0, 0.0, 0.0), np.zeros(3), source=GLOBAL_POSITION))
    np.testing.assert_allclose(flight.pos, start, atol=0.05)


def test_px4_follow_params_have_the_firmware_names_and_defaults():
    params = Flight("px4").ap.params
    assert {name: params[name] for name in ("FLW_TGT_HT", "FLW_TGT_DST", "FLW_TGT_FA", "FLW_TGT_ALT_M",
                                            "FLW_TGT_MAX_VEL", "FLW_TGT_RS")} == {
        "FLW_TGT_HT": 8.0, "FLW_TGT_DST": 8.0, "FLW_TGT_FA": 180.0, "FLW_TGT_ALT_M": 0.0, "FLW_TGT_MAX_VEL": 5.0,
        "FLW_TGT_RS": pytest.approx(0.1)}


# ----- ArduCopter -----

def _ardu_following(target: Target, **params: float) -> Flight:
    flight = _airborne("ardupilot")
    for name, value in {"FOLL_ENABLE": 1, **params}.items():
        flight.ap.params.set(name, value)
    fly(flight, 1.0, target)
    assert flight.ap.set_mode(ardupilot.FOLLOW_MODE) == ACCEPTED
    fly(flight, 0.02, target)
    return flight


def test_arducopter_follow_needs_foll_enable():
    flight = _airborne("ardupilot")
    assert flight.ap.set_mode(ardupilot.FOLLOW_MODE) == ardupilot.ARDUCOPTER.refused_result
    assert flight.ap.mode == "GUIDED"
    assert [text for _, text in flight.ap.events] == ["Set FOLL_ENABLE = 1",
                                                      "Mode change to FOLLOW failed: init failed"]


def test_arducopter_keeps_the_offset_it_had_and_clears_it_on_leaving():
    target = Target(_above_home(-10.0, 20.0, 0.0), np.array([1.0, 0.5, 0.0]), source=GLOBAL_POSITION)
    flight = _ardu_following(target)
    params = flight.ap.params
    assert params["FOLL_SYSID"] == TARGET_SYSID  # 0: the first sender heard
    # The offset is where the vehicle was from the target when the mode had its first estimate (NED).
    offset_ned = np.array([params["FOLL_OFS_X"], params["FOLL_OFS_Y"], params["FOLL_OFS_Z"]])
    np.testing.assert_allclose(offset_ned, [-(20.0 + 0.5), 10.0 - 1.0, -Z_M], atol=0.3)  # the lead moved on 1 s
    fly(flight, 30.0, target)
    kept = flight.pos - target.position(flight.t)
    np.testing.assert_allclose(kept, [offset_ned[1], offset_ned[0], -offset_ned[2]], atol=0.3)
    assert flight.ap.set_mode("LOITER") == ACCEPTED
    assert [params["FOLL_OFS_X"], params["FOLL_OFS_Y"], params["FOLL_OFS_Z"]] == [0.0, 0.0, 0.0]


def test_arducopter_set_offsets_ned_and_relative_to_the_leads_heading():
    target = Target(_above_home(0.0, 0.0, 0.0), np.zeros(3), source=GLOBAL_POSITION, heading_rad=math.pi / 2)
    flight = _ardu_following(target, FOLL_OFS_X=5.0, FOLL_OFS_Y=-3.0, FOLL_OFS_Z=-12.0)
    fly(flight, 20.0, target)
    np.testing.assert_allclose(flight.pos - target.position(flight.t), [-3.0, 5.0, 12.0], atol=0.1)
    flight.ap.params.set("FOLL_OFS_TYPE", 1)  # forward 5 of a lead heading east is east, right 3 is south
    fly(flight, 20.0, target)
    np.testing.assert_allclose(flight.pos - target.position(flight.t), [5.0, 3.0, 12.0], atol=0.1)


def test_arducopter_listens_to_foll_sysid_only_and_never_itself():
    lead = Target(_above_home(10.0, 0.0, 0.0), np.zeros(3), source=GLOBAL_POSITION)
    flight = _ardu_following(lead, FOLL_SYSID=TARGET_SYSID, FOLL_OFS_Z=-Z_M)
    fly(flight, 15.0, lead)
    np.testing.assert_allclose(flight.pos, _above_home(10.0, 0.0, Z_M), atol=0.1)
    for sender in (TARGET_SYSID + 1, flight.ap.system_id):
        fly(flight, 2.0, Target(_above_home(-30.0, 0.0, 0.0), np.zeros(3), source=GLOBAL_POSITION, sender=sender))
        fly(flight, 0.2, lead)
    np.testing.assert_allclose(flight.pos, _above_home(10.0, 0.0, Z_M), atol=0.1)


def test_arducopter_once_follow_target_is_heard_global_position_int_is_ignored():
    flight = _ardu_following(Target(_above_home(10.0, 0.0, 0.0), np.zeros(3), source=FOLLOW_TARGET),
                             FOLL_OFS_Z=-Z_M)
    fly(flight, 15.0, Target(_above_home(10.0, 0.0, 0.0), np.zeros(3)))
    fly(flight, 2.9, Target(_above_home(-20.0, 0.0, 0.0), np.zeros(3), source=GLOBAL_POSITION))
    np.testing.assert_allclose(flight.pos, _above_home(10.0, 0.0, Z_M), atol=0.1)


def test_arducopter_stops_and_holds_after_3_s_of_silence_and_beyond_foll_dist_max():
    target = Target(_above_home(0.0, 0.0, 0.0), np.array([2.0, 0.0, 0.0]), source=GLOBAL_POSITION)
    flight = _ardu_following(target, FOLL_OFS_Z=-Z_M)
    fly(flight, 10.0, target, silent_after_s=5.0)
    stopped = flight.pos.copy()
    fly(flight, 5.0, None)
    np.testing.assert_allclose(flight.pos, stopped, atol=0.05)
    far = Target(_above_home(200.0, 0.0, 0.0), np.zeros(3), source=GLOBAL_POSITION)  # FOLL_DIST_MAX is 100 m
    fly(flight, 5.0, far)
    np.testing.assert_allclose(flight.pos, stopped, atol=0.05)
    flight.ap.params.set("FOLL_DIST_MAX", 0.0)  # no limit
    fly(flight, 60.0, far)
    np.testing.assert_allclose(flight.pos, _above_home(200.0, 0.0, Z_M), atol=0.1)


def test_arducopter_follow_params_have_the_firmware_names_and_defaults():
    params = Flight("ardupilot").ap.params
    defaults = {"FOLL_ENABLE": 0, "FOLL_SYSID": 0, "FOLL_DIST_MAX": 100, "FOLL_OFS_TYPE": 0, "FOLL_OFS_X": 0,
                "FOLL_OFS_Y": 0, "FOLL_OFS_Z": 0, "FOLL_YAW_BEHAVE": 1, "FOLL_POS_P": 0.1, "FOLL_ALT_TYPE": 1,
                "FOLL_OPTIONS": 0, "FOLL_ACCEL_NE": 2.5, "FOLL_JERK_NE": 5, "FOLL_ACCEL_D": 2.5, "FOLL_JERK_D": 5,
                "FOLL_ACCEL_H": 90, "FOLL_JERK_H": 360}
    assert {name: params[name] for name in defaults} == pytest.approx(defaults)


def test_px4_reads_follow_targets_vel_field_whatever_its_capability_bits():
    flight = _airborne("px4")
    assert flight.ap.set_mode(px4.FOLLOW_MODE) == ACCEPTED
    # MAVSDK's reports: est_capabilities says position only, vel holds the velocity; PX4 flies it.
    pos0, vel = _above_home(), np.array([0.0, 2.0, 0.0])
    t0 = flight.t
    end = flight.t + 30.0
    while flight.t < end:
        if round((flight.t - t0) / REPORT_EVERY_S, 6).is_integer():
            flight.ap.hear_target(TargetFix(pos_enu_m=pos0 + vel * (flight.t - t0), vel_enu_mps=None, heading_rad=None,
                                            received_s=flight.t, source=FOLLOW_TARGET, vel_field_enu_mps=vel), 7)
        flight.step()
    offset = flight.pos - (pos0 + vel * (flight.t - t0))
    np.testing.assert_allclose(horizontal(offset), [0.0, -8.0], atol=0.5)  # behind a target walking north
