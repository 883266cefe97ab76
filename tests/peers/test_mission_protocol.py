"""The mission protocol's answers of the real firmware and of the personality, side by side.

One sequence of requests, right and wrong (more items than fit, an item out of sequence, a
second ground station, a request of an item that is not there, clears), is sent to real PX4
SIH / ArduCopter SITL and to a sitl-fleet vehicle of the same family; the MISSION_ACK results,
MISSION_COUNTs and request kinds each step brings back must be the same.
"""
from __future__ import annotations

import asyncio

import pytest

from protocol.dialect import mavlink as M
from protocol.link import Link, open_link
from protocol.mission import MISSION
from tests.integration.conftest import processes, sitl  # noqa: F401  (fixtures)

GCS = (255, M.MAV_COMP_ID_MISSIONPLANNER)
OTHER_GCS = (254, M.MAV_COMP_ID_MISSIONPLANNER)
SETTLE_S = 0.6  # the replies of one step have come by then (both answer within milliseconds)
ANSWERS = ("MISSION_ACK", "MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM_INT")


def waypoint(seq: int) -> M.MAVLink_message:
    return M.MAVLink_mission_item_int_message(0, 0, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                                              0, 1, 0, 0, 0, 0, 535670000 + 1000 * seq, 101060000, 20, MISSION)


async def answers(url: str, sysid: int, capacity: int, *, home_item: bool = False) -> list[list[tuple]]:
    """Each step's answers: (message, result or count or seq) in order of arrival. ``home_item``: first
    wait until the mission holds home (ArduCopter SITL refuses uploads with NO_SPACE until then)."""
    heard: list[M.MAVLink_message] = []
    link: Link = await open_link(url, source_system=GCS[0], source_component=GCS[1],
                                 on_message=lambda m: heard.append(m) if (
                                     m.get_type() in ANSWERS and m.get_srcSystem() == sysid) else None)
    try:
        beat = link.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid, 30.0)
        # A sitl-fleet vehicle answers whoever sends to it: say hello first.
        link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3))
        await beat

        async def step(*messages: M.MAVLink_message, sender: tuple[int, int] = GCS,
                       requests: bool = True) -> list[tuple]:
            """Send ``messages``; what came back. Without ``requests``, the vehicle's item requests are left
            out: an open upload's re-request (every 1 s on ArduCopter) may fall in any step."""
            heard.clear()
            link.mav.srcSystem, link.mav.srcComponent = sender
            for msg in messages:
                msg.target_system, msg.target_component = sysid, 1
                link.send(msg)
            link.mav.srcSystem, link.mav.srcComponent = GCS
            await asyncio.sleep(SETTLE_S)
            return [(m.get_type(), m.type if m.get_type() == "MISSION_ACK" else
                     m.count if m.get_type() == "MISSION_COUNT" else m.seq) for m in heard
                    if requests or not m.get_type().startswith("MISSION_REQUEST")]

        while home_item:
            reply = link.wait_for(lambda m: m.get_type() == "MISSION_COUNT" and m.get_srcSystem() == sysid, 5.0)
            link.send(M.MAVLink_mission_request_list_message(sysid, 1, MISSION))
            home_item = (await reply).count == 0
            await asyncio.sleep(1.0 if home_item else 0.0)
        steps = [
            await step(M.MAVLink_mission_count_message(0, 0, capacity + 1, MISSION)),
            await step(M.MAVLink_mission_count_message(0, 0, 2, MISSION)),
            await step(M.MAVLink_mission_count_message(0, 0, 2, MISSION), sender=OTHER_GCS, requests=False),
            await step(waypoint(0)),
            await step(waypoint(1)),
            await step(M.MAVLink_mission_request_list_message(0, 0, MISSION)),
            await step(M.MAVLink_mission_request_int_message(0, 0, 1, MISSION)),
            await step(M.MAVLink_mission_ack_message(0, 0, M.MAV_MISSION_ACCEPTED, MISSION)),
            await step(M.MAVLink_mission_clear_all_message(0, 0, MISSION)),
            await step(M.MAVLink_mission_clear_all_message(0, 0, M.MAV_MISSION_TYPE_ALL)),
        ]
        return steps
    finally:
        await link.aclose()


@pytest.mark.async_timeout_s(120.0)
async def test_arducopter_and_its_personality_answer_the_mission_protocol_alike(arducopter, sitl) -> None:
    (peer,) = arducopter(1)
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", count=1)
    real, ours = await asyncio.gather(answers(peer.url, peer.sysid, 650, home_item=True),
                                      answers(f"udpout:127.0.0.1:{fleet.base_port}", 1, 650, home_item=True))
    assert ours == real


@pytest.mark.async_timeout_s(120.0)
async def test_px4_and_its_personality_answer_the_mission_protocol_alike(px4, sitl) -> None:
    (peer,) = px4(1)
    fleet = sitl("--count", "1", "--autopilot", "px4", count=1)
    real, ours = await asyncio.gather(answers(peer.url, peer.sysid, 10000),
                                      answers(f"udpout:127.0.0.1:{fleet.base_port}", 1, 10000))
    assert ours == real
