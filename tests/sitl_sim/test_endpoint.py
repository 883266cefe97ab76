"""One vehicle endpoint without sockets: GCS heartbeats reach the failsafe, fenced setpoints are counted."""
from __future__ import annotations

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, position_target_type_mask
from sitl_sim.autopilot import make_autopilot
from sitl_sim.endpoint import VehicleEndpoint
from sitl_sim.telemetry import FleetTelemetry

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
HOME_M = np.array([30.0, 40.0, 0.0])
POS_ONLY = position_target_type_mask(position=True, velocity=False, acceleration=False, yaw=False, yaw_rate=False)


class _Link:
    def __init__(self) -> None:
        self.sent: list = []
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)

    def send(self, msg) -> None:
        self.sent.append(msg)


def _endpoint(family: str) -> tuple[VehicleEndpoint, _Link]:
    autopilot = make_autopilot(family, system_id=1, home_enu_m=HOME_M)
    state = np.zeros((1, 12))
    state[0, 0:3] = HOME_M + [0.0, 0.0, 10.0]
    telemetry = FleetTelemetry(state=state, thrust_n=np.zeros(1), home_enu_m=HOME_M[None, :], origin=ORIGIN)
    link = _Link()
    endpoint = VehicleEndpoint(autopilot=autopilot, link=link, fleet_origin=ORIGIN, clock=lambda: 0.0,
                               read_state=lambda: telemetry.row(0))
    return endpoint, link


def _from(msg, system: int, component: int = M.MAV_COMP_ID_MISSIONPLANNER):
    """``msg`` as received from (system, component): packed and decoded again."""
    mav = M.MAVLink(None, srcSystem=system, srcComponent=component)
    return mav.decode(bytearray(msg.pack(mav)))


def _gcs_heartbeat():
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)


def _local_target(north_m: float, east_m: float, down_m: float):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, north_m, east_m,
                                                           down_m, 0, 0, 0, 0, 0, 0, 0, 0)


def test_only_the_heartbeat_of_sysid_mygcs_feeds_the_gcs_failsafe():
    endpoint, _ = _endpoint("ardupilot")
    ap = endpoint.autopilot
    endpoint.on_message(_from(_gcs_heartbeat(), 1))  # its own id (an echo) is nobody's GCS
    endpoint.on_message(_from(_gcs_heartbeat(), 254))
    assert ap._gcs_seen_s is None
    endpoint.on_message(_from(_gcs_heartbeat(), 255))
    assert ap._gcs_seen_s == 0.0


def test_with_signing_only_a_signed_heartbeat_holds_the_gcs_failsafe_off():
    from protocol.signing import READ_ONLY_MESSAGES, enable_signing

    key = bytes(range(32))
    endpoint, link = _endpoint("ardupilot")
    enable_signing(link.mav, key, allow_unsigned=READ_ONLY_MESSAGES)
    ap = endpoint.autopilot
    endpoint.on_message(_from(_gcs_heartbeat(), 255))  # unsigned: read, but not trusted
    assert ap._gcs_seen_s is None
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=M.MAV_COMP_ID_MISSIONPLANNER)
    enable_signing(gcs, key)
    signed = link.mav.decode(bytearray(_gcs_heartbeat().pack(gcs)))
    assert signed.get_signed()
    endpoint.on_message(signed)
    assert ap._gcs_seen_s == 0.0


def test_a_setpoint_outside_the_fence_is_not_applied_counted_and_said():
    endpoint, link = _endpoint("px4")
    ap = endpoint.autopilot
    ap.params.set("GF_MAX_HOR_DIST", 2000.0)  # PX4 ships its fence off
    ap.params.set("GF_MAX_VER_DIST", 100.0)
    endpoint.on_message(_from(_local_target(50.0, 20.0, -10.0), 255))
    assert endpoint.rejected_packets == 0
    np.testing.assert_allclose(ap.target.pos_m, HOME_M + [20.0, 50.0, 10.0])
    for _ in range(5):
        endpoint.on_message(_from(_local_target(2500.0, 0.0, -10.0), 255))
    endpoint.on_message(_from(_local_target(0.0, 0.0, -150.0), 255))
    assert endpoint.rejected_packets == 6
    np.testing.assert_allclose(ap.target.pos_m, HOME_M + [20.0, 50.0, 10.0])
    texts = [m.text for m in link.sent if m.get_type() == "STATUSTEXT"]
    assert texts == ["Target outside fence: 2500 m from home > 2000"]  # one a second of sim time


def _command(command: int, *params: float, as_int_in_frame: int | None = None):
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    if as_int_in_frame is None:
        return M.MAVLink_command_long_message(1, 1, command, 0, *p)
    return M.MAVLink_command_int_message(1, 1, as_int_in_frame, command, 0, 0, *p[:4], 0, 0, p[6])


def _ack_of(endpoint: VehicleEndpoint, link: _Link, msg) -> int:
    endpoint.on_message(_from(msg, 255))
    (ack,) = [m for m in link.sent if m.get_type() == "COMMAND_ACK"]
    link.sent.clear()
    return ack.result


def test_a_mode_the_family_lacks_is_answered_as_its_firmware_does():
    copter, link = _endpoint("ardupilot")
    assert _ack_of(copter, link, _command(M.MAV_CMD_DO_SET_MODE, 1, 99)) == M.MAV_RESULT_FAILED
    assert copter.autopilot.mode == "STABILIZE"
    px4, link = _endpoint("px4")
    # An unknown main mode selects nothing, and no change is ACCEPTED; an unknown AUTO sub mode is refused.
    assert _ack_of(px4, link, _command(M.MAV_CMD_DO_SET_MODE, 1, 99, 0)) == M.MAV_RESULT_ACCEPTED
    assert _ack_of(px4, link, _command(M.MAV_CMD_DO_SET_MODE, 1, 4, 42)) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert px4.autopilot.mode == "AUTO.LOITER"  # still its boot mode


def test_px4_takes_command_int_only_in_its_global_frames():
    from protocol.autopilot_family import MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME

    px4, link = _endpoint("px4")
    assert _ack_of(px4, link, _command(65123, as_int_in_frame=M.MAV_FRAME_GLOBAL)) \
        == MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    assert _ack_of(px4, link, _command(65123, as_int_in_frame=M.MAV_FRAME_GLOBAL_INT)) == M.MAV_RESULT_UNSUPPORTED
    copter, link = _endpoint("ardupilot")
    assert _ack_of(copter, link, _command(65123, as_int_in_frame=M.MAV_FRAME_GLOBAL)) == M.MAV_RESULT_UNSUPPORTED


def test_autopilot_version_claims_only_what_the_personality_does():
    for family in ("ardupilot", "px4"):
        endpoint, _ = _endpoint(family)
        caps = endpoint.telemetry.autopilot_version(0.0, endpoint.read_state()).capabilities
        # The mission protocol for missions, fences and rally points, in both messages (sitl_sim.mission_server);
        # no FTP file system, no attitude targets.
        for present in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
                        M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE, M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY):
            assert caps & present, (family, present)
        for missing in (M.MAV_PROTOCOL_CAPABILITY_FTP, M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
                        M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST):
            assert not caps & missing, (family, missing)
        assert caps & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED and caps & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        # As the firmware: PX4 says its integers are bytewise; ArduPilot sets no encoding bit.
        assert bool(caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) == (family == "px4")


def test_an_unknown_parameter_is_answered_as_each_family_does():
    # PX4 main: PARAM_ERROR DOES_NOT_EXIST for a read by name or index and for a set; ArduCopter 4.7: nothing.
    px4, link = _endpoint("px4")
    count = len(px4.autopilot.params)
    px4.on_message(_from(M.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1), 255))
    px4.on_message(_from(M.MAVLink_param_request_read_message(1, 1, b"", count + 5), 255))
    px4.on_message(_from(M.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 3.0, M.MAV_PARAM_TYPE_REAL32), 255))
    errors = [m for m in link.sent if m.get_type() == "PARAM_ERROR"]
    assert [(e.param_id, e.param_index, e.error) for e in errors] == [
        ("NO_SUCH_PARAM", -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST), ("", count + 5, M.MAV_PARAM_ERROR_DOES_NOT_EXIST),
        ("NO_SUCH_PARAM", -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)]
    assert all((e.target_system, e.target_component) == (255, M.MAV_COMP_ID_MISSIONPLANNER) for e in errors)
    assert len(link.sent) == 3  # no STATUSTEXT beside them
    copter, link = _endpoint("ardupilot")
    copter.on_message(_from(M.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1), 255))
    copter.on_message(_from(M.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 3.0, M.MAV_PARAM_TYPE_REAL32), 255))
    assert link.sent == []
    # A known one is still answered with its PARAM_VALUE.
    copter.on_message(_from(M.MAVLink_param_request_read_message(1, 1, b"MAV_SYSID", -1), 255))
    assert [m.get_type() for m in link.sent] == ["PARAM_VALUE"]


def test_mission_messages_reach_the_mission_server_and_its_statustexts_follow():
    copter, link = _endpoint("ardupilot")
    copter.on_message(_from(M.MAVLink_mission_count_message(1, 1, 1, M.MAV_MISSION_TYPE_MISSION), 255))
    assert [m.get_type() for m in link.sent] == ["MISSION_REQUEST"]
    copter.on_message(_from(M.MAVLink_mission_item_int_message(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 20,
        M.MAV_MISSION_TYPE_MISSION), 255))
    assert [m.get_type() for m in link.sent[1:]] == ["MISSION_ACK", "STATUSTEXT"]
    assert link.sent[1].type == M.MAV_MISSION_ACCEPTED and link.sent[2].text == "Flight plan received"
    # A message for another system is not answered.
    copter.on_message(_from(M.MAVLink_mission_request_list_message(7, 1, M.MAV_MISSION_TYPE_MISSION), 255))
    assert len(link.sent) == 3


def test_do_reposition_as_mavsdk_sends_it_names_the_point_in_degrees_e7_and_amsl():
    from protocol.frames import geodetic_to_enu

    px4, link = _endpoint("px4")
    px4.autopilot.armed = True  # the point is kept only when armed
    lat, lon, alt = 47.398, 8.546, ORIGIN.alt_m + 20.0
    command = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                            M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, float("nan"),
                                            round(lat * 1e7), round(lon * 1e7), alt)
    px4.on_message(_from(command, 255))
    ack = next(m for m in link.sent if m.get_type() == "COMMAND_ACK")
    assert (ack.command, ack.result) == (M.MAV_CMD_DO_REPOSITION, M.MAV_RESULT_ACCEPTED)
    assert px4.autopilot.mode == "AUTO.LOITER"
    np.testing.assert_allclose(px4.autopilot._goto_m, geodetic_to_enu(lat, lon, alt, ORIGIN).reshape(3), atol=0.02)
    # PX4 main takes COMMAND_INT in MAV_FRAME_GLOBAL_INT only (MAVSDK 4.1's goto sends MAV_FRAME_GLOBAL: refused).
    from protocol.autopilot_family import MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    for frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        other = M.MAVLink_command_int_message(1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, float("nan"),
                                              round(lat * 1e7), round(lon * 1e7), 15.0)
        px4.on_message(_from(other, 255))
        assert [m.result for m in link.sent if m.get_type() == "COMMAND_ACK"][-1] == \
            MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    bad = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0,
                                        float("nan"), 0x7FFFFFFF, 0x7FFFFFFF, 15.0)
    px4.on_message(_from(bad, 255))
    assert [m.result for m in link.sent if m.get_type() == "COMMAND_ACK"][-1] == M.MAV_RESULT_DENIED  # 214 deg
    # ArduCopter takes the relative frame; outside GUIDED the mode-change flag switches to it.
    copter, copter_link = _endpoint("ardupilot")
    relative = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0,
                                             -1, 1, 0, float("nan"), round(lat * 1e7), round(lon * 1e7), 15.0)
    copter.on_message(_from(relative, 255))
    # Switched to GUIDED, the destination refused on the ground: FAILED, as its set_destination would be.
    assert copter.autopilot.mode == "GUIDED"
    assert [m.result for m in copter_link.sent if m.get_type() == "COMMAND_ACK"][-1] == M.MAV_RESULT_FAILED
    long_form = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_REPOSITION, 0, -1, 1, 0, float("nan"),
                                               float("nan"), float("nan"), float("nan"))
    px4.on_message(_from(long_form, 255))
    assert [m.result for m in link.sent if m.get_type() == "COMMAND_ACK"][-1] == M.MAV_RESULT_ACCEPTED
    np.testing.assert_allclose(px4.autopilot._goto_m, HOME_M + [0.0, 0.0, 10.0], atol=0.02)  # NaN: here


def _heard(family: str) -> tuple[VehicleEndpoint, list]:
    endpoint, _ = _endpoint(family)
    heard: list = []
    endpoint.autopilot.hear_target = lambda fix, sender: heard.append((fix, sender))  # type: ignore[method-assign]
    return endpoint, heard


def _follow_target(capabilities: int, lat_e7: int = 473979219, vel=(1.0, 2.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)):
    return M.MAVLink_follow_target_message(0, capabilities, lat_e7, 85455940, 490.0, list(vel), [0.0] * 3, list(q),
                                           [0.0] * 3, [0.0] * 3, 0)


def test_target_reports_reach_the_follow_mode_in_the_fleet_frame_with_their_sender():
    endpoint, heard = _heard("px4")
    yaw_90 = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))
    endpoint.on_message(_from(_follow_target(0b1001, q=yaw_90), 42))  # position and attitude, no velocity bit
    fix, sender = heard[-1]
    assert sender == 42 and fix.source == "follow-target"
    np.testing.assert_allclose(fix.pos_enu_m, [0.0, 20.0, 2.0], atol=0.05)  # 20 m north of the origin, 2 m up
    assert fix.vel_enu_mps is None  # est_capabilities' velocity bit is not set ...
    np.testing.assert_allclose(fix.vel_field_enu_mps, [2.0, 1.0, 0.0])  # ... the field is there (PX4 reads it)
    assert fix.heading_rad == pytest.approx(np.pi / 2)
    gpi = M.MAVLink_global_position_int_message(1000, 473979219, 85455940, 490_000, 2_000, 100, -50, 0, 9000)
    endpoint.on_message(_from(gpi, 43))
    fix, sender = heard[-1]
    assert sender == 43 and fix.source == "global-position" and fix.heading_rad == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(fix.vel_enu_mps, [-0.5, 1.0, 0.0])


def test_unusable_target_reports_are_dropped():
    endpoint, heard = _heard("ardupilot")
    endpoint.on_message(_from(_follow_target(0b0010), 42))  # no position bit
    endpoint.on_message(_from(M.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 65535), 43))  # no fix
    endpoint.on_message(_from(_follow_target(0b0011, lat_e7=950_000_000), 42))  # 95°N
    assert heard == []
    endpoint.on_message(_from(_follow_target(0b0011), 42))
    assert len(heard) == 1
