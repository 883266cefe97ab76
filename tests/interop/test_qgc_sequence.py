"""What QGroundControl asks first, asked of a fleet that streams to it with ``--out``.

QGroundControl listens on UDP 14550; ``sitl-fleet --out udp:127.0.0.1:14550`` sends every
vehicle there unasked, and QGroundControl answers from that socket. Its first requests, for
each vehicle it hears: AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE, or the older
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES), the whole parameter list, HOME_POSITION, and the
mission, fence and rally counts. This test plays that part for a PX4 and an ArduPilot
vehicle on one listening socket.
"""
from __future__ import annotations

import asyncio
import socket


from protocol.commands import request_message, send_command
from protocol.defaults import GCS_SYSTEM_ID
from protocol.dialect import mavlink as M
from protocol.link import Link, open_link
from protocol.param_protocol import ParamEncoding, fetch_all_params

QGC_COMPONENT = M.MAV_COMP_ID_MISSIONPLANNER
MISSION_TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY)
ENCODING = {M.MAV_AUTOPILOT_PX4: ParamEncoding.BYTEWISE, M.MAV_AUTOPILOT_ARDUPILOTMEGA: ParamEncoding.C_CAST}
CAPABILITY = {M.MAV_AUTOPILOT_PX4: M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
              M.MAV_AUTOPILOT_ARDUPILOTMEGA: M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT}  # ArduPilot sets no ENCODE bit
TIMEOUT_S = 5.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


async def first_contact(link: Link, sysid: int) -> dict[str, object]:
    """QGroundControl's first requests to vehicle ``sysid``; what each returned."""
    beat = await link.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid, TIMEOUT_S)
    target = {"target_system": sysid, "target_component": M.MAV_COMP_ID_AUTOPILOT1}
    version = await request_message(link, message_id=M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, **target)
    legacy = link.wait_for(lambda m: m.get_type() == "AUTOPILOT_VERSION" and m.get_srcSystem() == sysid, TIMEOUT_S)
    capabilities_ack = await send_command(link, command=M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, params=(1,),
                                          **target)
    await legacy
    params = await fetch_all_params(link, encoding=ENCODING[beat.autopilot], **target)
    home = await request_message(link, message_id=M.MAVLINK_MSG_ID_HOME_POSITION, **target)
    counts = {}
    for mission_type in MISSION_TYPES:
        reply = link.wait_for(lambda m, t=mission_type: (m.get_type() == "MISSION_COUNT" and m.get_srcSystem() == sysid
                                                         and m.mission_type == t), TIMEOUT_S)
        link.send(M.MAVLink_mission_request_list_message(sysid, M.MAV_COMP_ID_AUTOPILOT1, mission_type))
        message = await reply
        counts[mission_type] = (message.count, message.target_system, message.target_component)
    return {"heartbeat": beat, "version": version, "capabilities_ack": capabilities_ack, "params": params,
            "home": home, "counts": counts}


def test_a_qgroundcontrol_like_client_on_the_out_port_gets_what_it_asks_first(sitl):
    port = free_udp_port()

    async def body() -> list[dict[str, object]]:
        link = await open_link(f"udpin:127.0.0.1:{port}", source_system=GCS_SYSTEM_ID, source_component=QGC_COMPONENT)
        try:
            sitl("--count", "2", "--autopilot", "px4,ardupilot", "--out", f"udp:127.0.0.1:{port}", count=2)
            return [await first_contact(link, sysid) for sysid in (1, 2)]
        finally:
            await link.aclose()

    families = (M.MAV_AUTOPILOT_PX4, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    for sysid, autopilot, seen in zip((1, 2), families, asyncio.run(body())):
        beat = seen["heartbeat"]
        assert (beat.autopilot, beat.type, beat.get_srcComponent()) == (autopilot, M.MAV_TYPE_QUADROTOR,
                                                                       M.MAV_COMP_ID_AUTOPILOT1)
        assert beat.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        version = seen["version"]
        assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert version.capabilities & CAPABILITY[autopilot]
        assert seen["capabilities_ack"].accepted
        sysid_param = "MAV_SYS_ID" if autopilot == M.MAV_AUTOPILOT_PX4 else "MAV_SYSID"
        assert seen["params"][sysid_param] == sysid  # an INT32, read back in the family's encoding
        assert seen["home"].altitude != 0 and seen["home"].latitude != 0
        # Nothing uploaded yet; ArduPilot's mission holds home as item 0 once it has one.
        home_item = int(autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA)
        assert seen["counts"] == {t: (home_item if t == M.MAV_MISSION_TYPE_MISSION else 0, GCS_SYSTEM_ID, QGC_COMPONENT)
                                  for t in MISSION_TYPES}
