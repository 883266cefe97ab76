"""What no vehicle can report is dropped, counted and never acted on; what a real vehicle does
(an estimator reset, a reboot, a reordered packet, a real disarm) still gets through."""
from __future__ import annotations

import math

from gcs.flight.plausibility import (EVIDENCE_REPORTS, JUMP_MARGIN_M, MAX_LOCAL_HORIZONTAL_M, MAX_SPEED_MPS,
                                    REORDER_TOLERANCE_S, PositionCheck, position_bound_problem, reachable_m)
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.modes import px4_base_mode, px4_custom_mode

SYSID, COMPID = 1, 1
OFFBOARD = px4_custom_mode("OFFBOARD")


class _Link:
    def send(self, msg) -> None:
        pass


def _vehicle() -> Vehicle:
    vehicle = Vehicle("udpout:127.0.0.1:14540", fleet_origin=GeoPoint(53.567, 10.106, 10.0))
    vehicle.link = _Link()
    vehicle.system_id, vehicle.component_id = SYSID, COMPID
    vehicle.autopilot, vehicle.mav_type = M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR
    return vehicle


def _from_autopilot(msg: M.MAVLink_message) -> M.MAVLink_message:
    msg.pack(M.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID))
    return msg


def _position(time_ms: int, north_m: float, east_m: float = 0.0) -> M.MAVLink_message:
    return _from_autopilot(M.MAVLink_local_position_ned_message(time_ms, north_m, east_m, -10.0, 1.0, 0.0, 0.0))


def _heartbeat(*, armed: bool, autopilot: int = M.MAV_AUTOPILOT_PX4, mav_type: int = M.MAV_TYPE_QUADROTOR,
               mode: str = "OFFBOARD") -> M.MAVLink_message:
    return _from_autopilot(M.MAVLink_heartbeat_message(mav_type, autopilot, px4_base_mode(mode, armed=armed),
                                                       px4_custom_mode(mode), M.MAV_STATE_ACTIVE, 3))


def test_the_bounds_refuse_what_the_issue_sent_and_take_a_fast_real_flight():
    assert position_bound_problem((1e9, -1e9, -10.0), (0.0, 0.0, 0.0)) is not None
    assert position_bound_problem((0.0, 0.0, 0.0), (MAX_SPEED_MPS, 1.0, 0.0)) is not None
    assert position_bound_problem((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0)) is not None
    assert position_bound_problem((MAX_LOCAL_HORIZONTAL_M * 0.9, 5_000.0, -120.0), (40.0, 0.0, -3.0)) is None


def test_a_jump_further_than_it_could_fly_is_refused_then_taken_once_time_allows():
    check = PositionCheck()
    assert check.problem(10.0, (0.0, 0.0, -10.0)) is None
    jump = (JUMP_MARGIN_M + MAX_SPEED_MPS * 0.02 + 1.0, 0.0, -10.0)
    assert check.problem(10.02, jump) is not None  # 20 ms later: 3 m of flight plus the margin, not 54 m
    assert check.problem(10.05, jump) is None  # 50 ms after the last accepted: reachable (57.5 m)
    assert reachable_m(-1.0) == JUMP_MARGIN_M  # a reordered older report: the margin only


def test_an_estimator_reset_is_taken_once_the_vehicle_keeps_to_its_new_track():
    vehicle = _vehicle()
    vehicle.receive(_position(100_000, 0.0))
    for i in range(1, EVIDENCE_REPORTS + 1):  # reset 5 km east (a new GPS), 20 Hz from there on
        vehicle.receive(_position(100_000 + 50 * i, 0.0, 5_000.0 + 0.05 * i))
    assert vehicle.rejected_messages == EVIDENCE_REPORTS - 1
    assert vehicle.local_position.pos_ned_m[1] > 5_000.0


def test_a_flood_of_copies_of_one_jumped_position_never_becomes_evidence():
    vehicle = _vehicle()
    vehicle.receive(_position(100_000, 0.0))
    spoofed = _position(100_020, 0.0, 5_000.0)
    for _ in range(1000):
        vehicle.receive(spoofed)
    assert vehicle.rejected_messages == 1000 and vehicle.local_position.pos_ned_m[1] == 0.0
    vehicle.receive(_position(100_040, 0.1))  # the real vehicle's next report is taken as ever
    assert vehicle.local_position.time_s == 100.04


def test_time_running_backwards_is_refused_unless_a_reboot_is_evident():
    vehicle = _vehicle()
    vehicle.receive(_position(300_000, 0.0))
    vehicle.receive(_position(300_000 - int(REORDER_TOLERANCE_S * 1000) + 100, 0.0))  # reordered: taken
    assert vehicle.rejected_messages == 0 and vehicle.time_s == 300.0
    stale = _position(1_000, 0.0)
    for _ in range(100):
        vehicle.receive(stale)  # a replayed or spoofed old packet, however often, is no reboot
    assert vehicle.rejected_messages == 100 and vehicle.time_s == 300.0
    for i in range(EVIDENCE_REPORTS):  # a real reboot: its clock runs on from near zero
        vehicle.receive(_position(2_000 + 50 * i, 0.0))
    assert vehicle.time_s == (2_000 + 50 * (EVIDENCE_REPORTS - 1)) / 1000


def test_a_heartbeat_of_another_autopilot_or_type_is_ignored():
    vehicle = _vehicle()
    vehicle.receive(_heartbeat(armed=True))
    vehicle.receive(_heartbeat(armed=False, autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA))
    vehicle.receive(_heartbeat(armed=False, mav_type=M.MAV_TYPE_HEXAROTOR))
    assert vehicle.armed and vehicle.rejected_messages == 2


def test_implausible_telemetry_does_not_keep_a_silent_vehicle_alive():
    vehicle = _vehicle()
    vehicle.receive(_position(100_000, 0.0))
    heard_s = vehicle.last_heard_wall_s
    vehicle.receive(_position(100_050, 1e9))
    vehicle.receive(_heartbeat(armed=True, autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA))
    assert vehicle.last_heard_wall_s == heard_s
    vehicle.receive(_position(100_100, 0.1))
    assert vehicle.last_heard_wall_s > heard_s


def test_a_real_disarm_amid_a_flood_releases_the_vehicle_on_its_first_heartbeat():
    vehicle = _vehicle()
    vehicle.guard = lambda v: None if v.armed else "disarmed"
    vehicle.receive(_heartbeat(armed=True))
    for _ in range(100):
        vehicle.receive(_heartbeat(armed=False, autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA))
        vehicle.receive(_position(100_000, 1e9))
    assert vehicle.released is None
    vehicle.receive(_heartbeat(armed=False))
    assert vehicle.released == "disarmed"
