"""The vehicle side of the mission protocol (sitl_sim.mission_server), message by message, against
what PX4 (main, SIH) and ArduCopter 4.7-dev SITL answered when asked the same (../shared/peers)."""
from __future__ import annotations

import pytest

from protocol.ardupilot import ARDUCOPTER_MISSION
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.mission import FENCE, MISSION, RALLY
from protocol.px4 import PX4_MISSION
from sitl_sim.mission_server import MissionServer, State

HOME = GeoPoint(lat_deg=53.567, lon_deg=10.106, alt_m=10.0)
GCS = (255, 190)
OTHER_GCS = (254, 190)
FACTS = {"px4": PX4_MISSION, "ardupilot": ARDUCOPTER_MISSION}


class Vehicle:
    """A mission server and what it said; ``send`` returns the replies to one message."""

    def __init__(self, family: str) -> None:
        self.texts: list[tuple[int, str]] = []
        self.server = MissionServer(facts=FACTS[family], home=HOME, say=lambda sev, text: self.texts.append((sev, text)))
        self.mav = M.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
        self.now_s = 0.0

    def send(self, msg: M.MAVLink_message, sender: tuple[int, int] = GCS) -> list[M.MAVLink_message]:
        self.mav.srcSystem, self.mav.srcComponent = sender
        decoded = self.mav.decode(bytearray(msg.pack(self.mav)))
        return self.server.handle(decoded, self.now_s)

    def advance(self, seconds: float, step_s: float = 0.05) -> list[M.MAVLink_message]:
        out = []
        end = self.now_s + seconds
        while self.now_s < end - 1e-9:
            self.now_s += step_s
            out += self.server.poll(self.now_s)
        return out


def count(n: int, mission_type: int = MISSION) -> M.MAVLink_message:
    return M.MAVLink_mission_count_message(1, 1, n, mission_type)


def item(seq: int, *, command: int = M.MAV_CMD_NAV_WAYPOINT, frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
         mission_type: int = MISSION, param1: float = 0.0, lat_e7: int = 535680000, z: float = 20.0,
         current: int = 0) -> M.MAVLink_message:
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, current, 1, param1, 0.0, 0.0, 0.0,
                                              lat_e7 + seq * 1000, 101060000, z, mission_type)


def kinds(replies: list[M.MAVLink_message]) -> list[str]:
    return [r.get_type() for r in replies]


def ack_of(replies: list[M.MAVLink_message]) -> int:
    acks = [r for r in replies if r.get_type() == "MISSION_ACK"]
    assert len(acks) == 1, kinds(replies)
    return acks[0].type


def upload(v: Vehicle, items: list[M.MAVLink_message], mission_type: int = MISSION) -> int:
    """Upload ``items`` the way MAVSDK does; the final MISSION_ACK's result."""
    replies = v.send(count(len(items), mission_type))
    for msg in items:
        assert kinds(replies)[-1] in ("MISSION_REQUEST_INT", "MISSION_REQUEST"), kinds(replies)
        assert replies[-1].seq == msg.seq and replies[-1].mission_type == mission_type
        replies = v.send(msg)
    return ack_of(replies)


def download(v: Vehicle, mission_type: int = MISSION) -> list[M.MAVLink_message]:
    (reply,) = v.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    assert reply.get_type() == "MISSION_COUNT" and (reply.target_system, reply.target_component) == GCS
    got = []
    for seq in range(reply.count):
        (one,) = v.send(M.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        assert one.get_type() == "MISSION_ITEM_INT" and one.seq == seq
        got.append(one)
    v.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, mission_type))
    return got


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
@pytest.mark.parametrize("mission_type", [MISSION, FENCE, RALLY])
def test_what_is_uploaded_downloads_again_for_each_type(family, mission_type):
    v = Vehicle(family)
    command = {MISSION: M.MAV_CMD_NAV_WAYPOINT, FENCE: M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
               RALLY: M.MAV_CMD_NAV_RALLY_POINT}[mission_type]
    sent = [item(seq, command=command, mission_type=mission_type, param1=30.0) for seq in range(3)]
    assert upload(v, sent, mission_type) == M.MAV_MISSION_ACCEPTED
    assert v.server.state is State.IDLE
    got = download(v, mission_type)
    start = 1 if family == "ardupilot" and mission_type == MISSION else 0  # ArduPilot's item 0 is home
    for one, original in zip(got[start:], sent[start:]):
        assert (one.command, one.x, one.y, one.z, one.param1, one.mission_type) == (
            original.command, original.x, original.y, original.z, original.param1, mission_type)
    assert len(got) == 3


def test_arducopter_item_zero_is_home_and_an_empty_mission_still_has_it():
    v = Vehicle("ardupilot")
    (reply,) = v.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert reply.count == 1  # home, once the vehicle has one
    (home,) = v.send(M.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    assert (home.frame, home.command, home.x, home.y, home.z) == (M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT,
                                                                 535670000, 101060000, 10.0)
    # What a ground station uploads as item 0 reads back as home; the rest in the float frame numbers.
    assert upload(v, [item(0, z=99.0), item(1)]) == M.MAV_MISSION_ACCEPTED
    assert (0, M.MAV_SEVERITY_INFO, "Flight plan received") == (0, *v.texts[-1])
    got = download(v)
    assert got[0].z == 10.0 and got[1].frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert ack_of(v.send(M.MAVLink_mission_clear_all_message(1, 1, MISSION))) == M.MAV_MISSION_ACCEPTED
    (reply,) = v.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert reply.count == 0
    assert v.send(M.MAVLink_mission_request_int_message(1, 1, 0, MISSION))[0].get_type() == "MISSION_ITEM_INT"


def test_px4_downloads_global_frames_in_the_numbering_of_the_message_asked_with():
    v = Vehicle("px4")
    assert upload(v, [item(0, frame=M.MAV_FRAME_GLOBAL), item(1, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT)]) \
        == M.MAV_MISSION_ACCEPTED
    assert [i.frame for i in download(v)] == [M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT]
    v.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    (legacy,) = v.send(M.MAVLink_mission_request_message(1, 1, 0, MISSION))
    assert legacy.get_type() == "MISSION_ITEM" and legacy.frame == M.MAV_FRAME_GLOBAL
    assert legacy.x == pytest.approx(53.568, abs=1e-6)


def test_legacy_mission_items_upload_with_degrees_as_floats():
    for family in ("px4", "ardupilot"):
        v = Vehicle(family)
        replies = v.send(count(1))
        if family == "px4":
            assert kinds(replies) == ["MISSION_REQUEST_INT"]  # until the ground station speaks the legacy kind
        legacy = M.MAVLink_mission_item_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT,
                                                0, 1, 0, 0, 0, 0, 53.5681, 10.1062, 15.0, MISSION)
        assert ack_of(v.send(legacy)) == M.MAV_MISSION_ACCEPTED
        stored = v.server.items[MISSION][-1]
        # float32 degrees carry about 1e-6 deg (0.1 m) here, as on the firmware
        assert (stored.x, stored.y, stored.z) == (pytest.approx(535681000, abs=50), pytest.approx(101062000, abs=50), 15.0)
        assert kinds(v.send(count(1)))[-1] == "MISSION_REQUEST"  # the legacy kind from now on (ArduPilot: always)
    assert ("got MISSION_ITEM; GCS should send MISSION_ITEM_INT" in [t for _, t in v.texts])


@pytest.mark.parametrize("family, mission_type, capacity", [
    ("px4", MISSION, 10000), ("px4", FENCE, 64), ("px4", RALLY, 32),
    ("ardupilot", MISSION, 650), ("ardupilot", FENCE, 70), ("ardupilot", RALLY, 46)])
def test_more_items_than_the_family_stores_get_no_space(family, mission_type, capacity):
    v = Vehicle(family)
    assert ack_of(v.send(count(capacity + 1, mission_type))) == M.MAV_MISSION_NO_SPACE
    assert v.server.state is State.IDLE
    assert kinds(v.send(count(capacity, mission_type))) in (["MISSION_REQUEST_INT"], ["MISSION_REQUEST"])
    if family == "ardupilot":
        assert (M.MAV_SEVERITY_WARNING, f"Only {capacity} items are supported") in v.texts


@pytest.mark.parametrize("family, result", [("px4", M.MAV_MISSION_ERROR), ("ardupilot", M.MAV_MISSION_DENIED)])
def test_a_second_ground_station_cannot_upload_while_one_is(family, result):
    v = Vehicle(family)
    v.send(count(2))
    replies = v.send(count(2), sender=OTHER_GCS)
    assert ack_of(replies) == result and (replies[0].target_system, replies[0].target_component) == OTHER_GCS
    assert ack_of(v.send(item(0), sender=OTHER_GCS)) == result
    # The first one's upload goes on.
    assert kinds(v.send(item(0)))[-1] in ("MISSION_REQUEST_INT", "MISSION_REQUEST")
    assert ack_of(v.send(item(1))) == M.MAV_MISSION_ACCEPTED


def test_an_item_out_of_sequence_is_ignored_by_px4_and_refused_by_arducopter():
    px4 = Vehicle("px4")
    px4.send(count(2))
    assert px4.send(item(1)) == []
    copter = Vehicle("ardupilot")
    copter.send(count(2))
    assert ack_of(copter.send(item(1))) == M.MAV_MISSION_INVALID_SEQUENCE
    for v in (px4, copter):  # either way the upload still waits for item 0
        assert v.server.state is State.UPLOAD
        assert upload(v, [item(0), item(1)]) == M.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_an_unsupported_frame_or_command_ends_the_upload_with_its_result(family):
    v = Vehicle(family)
    v.send(count(2))
    assert ack_of(v.send(item(0, frame=M.MAV_FRAME_LOCAL_NED))) == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert v.server.state is State.IDLE
    v.send(count(2))
    assert ack_of(v.send(item(0, command=31000))) == M.MAV_MISSION_UNSUPPORTED
    v.send(count(1, RALLY))
    expected = M.MAV_MISSION_ACCEPTED if family == "px4" else M.MAV_MISSION_UNSUPPORTED  # PX4 stores any command
    assert ack_of(v.send(item(0, mission_type=RALLY))) == expected


def test_px4_refuses_fence_items_in_a_mission_and_polygons_of_fewer_than_three_vertices():
    v = Vehicle("px4")
    v.send(count(1))
    assert ack_of(v.send(item(0, command=M.MAV_CMD_NAV_RALLY_POINT))) == M.MAV_MISSION_ERROR
    v.send(count(2, FENCE))
    vertex = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    assert ack_of(v.send(item(0, command=vertex, param1=2, mission_type=FENCE))) == M.MAV_MISSION_ERROR
    square = [item(seq, command=vertex, param1=4, mission_type=FENCE) for seq in range(4)]
    assert upload(v, square, FENCE) == M.MAV_MISSION_ACCEPTED


def test_arducopter_checks_a_fence_polygon_when_the_upload_completes_and_keeps_the_old_fence():
    v = Vehicle("ardupilot")
    vertex = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    triangle = [item(seq, command=vertex, param1=3, mission_type=FENCE) for seq in range(3)]
    assert upload(v, triangle, FENCE) == M.MAV_MISSION_ACCEPTED
    assert upload(v, [item(0, command=vertex, param1=3, mission_type=FENCE)], FENCE) == M.MAV_MISSION_ERROR
    assert [t for _, t in v.texts[-2:]] == ["Incorrect item count", "Fence validation failed"]
    assert len(v.server.items[FENCE]) == 3


@pytest.mark.parametrize("family, interval_s, timeout_s", [("px4", 0.25, 5.0), ("ardupilot", 1.0, 8.0)])
def test_the_vehicle_re_requests_a_missing_item_and_gives_up_at_the_firmware_timeout(family, interval_s, timeout_s):
    v = Vehicle(family)
    v.send(count(2))
    v.send(item(0))  # item 1 never comes
    replies = [r for r in v.advance(timeout_s + 0.5, step_s=0.01) if r.get_type() != "MISSION_CURRENT"]
    requests = [r for r in replies if r.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
    assert {r.seq for r in requests} == {1}
    assert len(requests) == pytest.approx(timeout_s / interval_s, abs=2)
    assert v.server.state is State.IDLE
    if family == "ardupilot":
        assert ack_of(replies) == M.MAV_MISSION_OPERATION_CANCELLED
        assert v.texts[-1] == (M.MAV_SEVERITY_WARNING, "Mission upload timeout")
    else:
        assert "MISSION_ACK" not in kinds(replies)
        assert v.texts[-1] == (M.MAV_SEVERITY_CRITICAL, "Operation timeout")
    # Nothing was stored by PX4 (its upload is atomic); ArduPilot wrote item 0 as it came.
    assert len(v.server.items[MISSION]) == (1 if family == "ardupilot" else 0)


def test_px4_answers_a_repeated_mission_count_with_the_request_again():
    v = Vehicle("px4")
    (first,) = v.send(count(2))
    (again,) = v.send(count(2))
    assert (first.seq, again.seq) == (0, 0)
    v.send(item(0))
    assert ack_of(v.send(count(2))) == M.MAV_MISSION_ERROR  # busy: already receiving
    assert ack_of(v.send(item(1))) == M.MAV_MISSION_ACCEPTED
    assert ack_of(v.send(item(1))) == M.MAV_MISSION_ACCEPTED  # our ACK was lost: the last item again


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_a_request_of_an_item_the_vehicle_lacks_is_answered(family):
    v = Vehicle(family)
    upload(v, [item(0), item(1)])
    v.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    replies = v.send(M.MAVLink_mission_request_int_message(1, 1, 7, MISSION))
    if family == "ardupilot":
        assert kinds(replies) == ["MISSION_COUNT", "MISSION_ACK"] and replies[0].count == 2
        assert ack_of(replies) == M.MAV_MISSION_INVALID_SEQUENCE
    else:
        assert ack_of(replies) == M.MAV_MISSION_ERROR and v.server.state is State.IDLE


def test_px4_ignores_a_second_download_and_times_out_an_abandoned_one():
    v = Vehicle("px4")
    upload(v, [item(0), item(1)])
    v.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert v.send(M.MAVLink_mission_request_list_message(1, 1, MISSION), sender=OTHER_GCS) == []
    assert v.texts[-1][1] == "Mission download request ignored, already active"
    v.advance(5.5)
    assert v.server.state is State.IDLE


@pytest.mark.parametrize("family, result", [("px4", M.MAV_MISSION_ACCEPTED), ("ardupilot", M.MAV_MISSION_UNSUPPORTED)])
def test_clearing_every_type_at_once(family, result):
    v = Vehicle(family)
    upload(v, [item(0, command=M.MAV_CMD_NAV_RALLY_POINT, mission_type=RALLY, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT)],
           RALLY)
    assert ack_of(v.send(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL))) == result
    assert len(v.server.items[RALLY]) == (0 if result == M.MAV_MISSION_ACCEPTED else 1)
    assert ack_of(v.send(M.MAVLink_mission_clear_all_message(1, 1, RALLY))) == M.MAV_MISSION_ACCEPTED
    assert v.server.items[RALLY] == []


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_set_current_answers_mission_current_and_an_index_not_in_the_list_is_not_taken(family):
    v = Vehicle(family)
    upload(v, [item(0), item(1), item(2)])
    (current,) = v.send(M.MAVLink_mission_set_current_message(1, 1, 2))
    assert current.get_type() == "MISSION_CURRENT" and current.seq == 2
    assert current.total == (2 if family == "ardupilot" else 3)  # ArduPilot does not count home
    assert current.mission_state == M.MISSION_STATE_NOT_STARTED
    assert v.send(M.MAVLink_mission_set_current_message(1, 1, 9)) == []
    assert v.server.current_seq == 2
    if family == "px4":
        assert v.texts[-1] == (M.MAV_SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list")


def test_px4_sends_mission_current_once_a_second_and_arducopter_only_when_asked():
    px4, copter = Vehicle("px4"), Vehicle("ardupilot")
    currents = [r for r in px4.advance(3.5) if r.get_type() == "MISSION_CURRENT"]
    assert len(currents) == 3
    assert (currents[0].total, currents[0].mission_state) == (65535, M.MISSION_STATE_NO_MISSION)
    assert copter.advance(3.0) == []
    assert copter.server.next_poll_s == float("inf")  # the endpoint skips it on every tick


def test_an_unknown_mission_type_is_refused_at_once():
    for family, result in (("px4", M.MAV_MISSION_NO_SPACE), ("ardupilot", M.MAV_MISSION_UNSUPPORTED)):
        v = Vehicle(family)
        assert ack_of(v.send(count(3, 7))) == result
        assert ack_of(v.send(M.MAVLink_mission_request_list_message(1, 1, 7))) == result
