"""A three-waypoint mission flown by real PX4 SIH / ArduCopter SITL and by a sitl-fleet vehicle of the
same family: the MISSION_ITEM_REACHED sequence must be the same, and the time from the first
waypoint reached to the last close (both fly the same legs at the family's default speeds).

One client drives both, as a ground station would: upload with the mission protocol, then
MAV_CMD_MISSION_START (PX4: it arms too; ArduCopter: armed in GUIDED first, then AUTO with a
NAV_TAKEOFF first). Everything runs at 1x, so the receipt time is the vehicle's time.
"""
from __future__ import annotations

import asyncio
import time

import pytest

from benchmarks.peers import Home
from protocol.commands import send_command
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic
from protocol.link import Link, open_link
from protocol.mission import MISSION
from tests.integration.conftest import processes, sitl  # noqa: F401  (fixtures)

GCS = (255, M.MAV_COMP_ID_MISSIONPLANNER)
HOME = GeoPoint(lat_deg=53.5673594, lon_deg=10.1064528, alt_m=10.0)
LEGS_ENU_M = ((0.0, 40.0), (40.0, 40.0), (40.0, 0.0))  # from home, at ALT_M
ALT_M = 10.0
FLIGHT_TIMEOUT_S = 150.0
ARM_TIMEOUT_S = 90.0  # ArduCopter SITL arms some 43 s after boot


def mission_items(family: str) -> list[M.MAVLink_message]:
    """The mission as uploaded: ArduCopter's home item 0 and a NAV_TAKEOFF first, then the waypoints."""
    items = []
    if family == "ardupilot":
        items.append((M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0.0))  # home: the vehicle writes its own
        items.append((M.MAV_CMD_NAV_TAKEOFF, 0, 0, ALT_M))
    for east, north in LEGS_ENU_M:
        lat, lon, _ = enu_to_geodetic([east, north, 0.0], HOME)
        items.append((M.MAV_CMD_NAV_WAYPOINT, round(float(lat) * 1e7), round(float(lon) * 1e7), ALT_M))
    return [M.MAVLink_mission_item_int_message(0, 0, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1,
                                               0.0, 0.0, 0.0, float("nan"), x, y, z, MISSION)
            for seq, (command, x, y, z) in enumerate(items)]


async def fly(url: str, sysid: int, family: str) -> list[tuple[int, float]]:
    """Upload, start and fly the mission; each MISSION_ITEM_REACHED as (seq, seconds since the start)."""
    reached: list[tuple[int, float]] = []
    link: Link = await open_link(url, source_system=GCS[0], source_component=GCS[1])
    try:
        beat = link.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid, 30.0)
        link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3))
        await beat
        # A ground station's 1 Hz heartbeat: the personality's GCS failsafe (FS_GCS_ENABLE 5) counts on it.
        heartbeats = asyncio.create_task(heartbeat(link))
        deadline = time.monotonic() + ARM_TIMEOUT_S
        # ArduCopter SITL answers NO_SPACE until it has a home (its item 0): try again each second.
        while (result := await upload(link, sysid, mission_items(family))) == M.MAV_MISSION_NO_SPACE \
                and time.monotonic() < deadline:
            await asyncio.sleep(1.0)
        assert result == M.MAV_MISSION_ACCEPTED, f"upload refused: {result}"
        start = await arm_and_start(link, sysid, family)
        last_seq = len(mission_items(family)) - 1

        def on_reached(msg: M.MAVLink_message) -> bool:
            if msg.get_type() == "MISSION_ITEM_REACHED" and msg.get_srcSystem() == sysid:
                if not reached or reached[-1][0] != msg.seq:  # ArduCopter repeats it in its stream group
                    reached.append((msg.seq, time.monotonic() - start))
                return msg.seq == last_seq
            return False
        await link.wait_for(on_reached, FLIGHT_TIMEOUT_S)
        heartbeats.cancel()
        return reached
    finally:
        await link.aclose()


async def heartbeat(link: Link) -> None:
    while True:
        link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3))
        await asyncio.sleep(1.0)


async def upload(link: Link, sysid: int, items: list[M.MAVLink_message]) -> int:
    """The mission protocol's upload, answering each MISSION_REQUEST(_INT); the MISSION_ACK's result."""
    ack = link.wait_for(lambda m: m.get_type() == "MISSION_ACK" and m.get_srcSystem() == sysid, 30.0)

    def answer(msg: M.MAVLink_message) -> bool:
        if msg.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and msg.get_srcSystem() == sysid:
            item = items[msg.seq]
            item.target_system, item.target_component = sysid, 1
            link.send(item)
        return False
    watcher = link.wait_for(answer, 30.0)
    link.send(M.MAVLink_mission_count_message(sysid, 1, len(items), MISSION))
    result = await ack
    watcher.cancel()
    return result.type


async def arm_and_start(link: Link, sysid: int, family: str) -> float:
    """Arm (retrying while the pre-arm checks fail) and start the mission; the start's monotonic time."""
    deadline = time.monotonic() + ARM_TIMEOUT_S
    if family == "ardupilot":
        await send_command(link, target_system=sysid, target_component=1, command=M.MAV_CMD_DO_SET_MODE,
                           params=(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4))  # GUIDED
    while True:
        command = M.MAV_CMD_MISSION_START if family == "px4" else M.MAV_CMD_COMPONENT_ARM_DISARM
        result = await send_command(link, target_system=sysid, target_component=1, command=command,
                                    params=(0.0, 0.0) if family == "px4" else (1.0,))
        if result.accepted:
            break
        assert time.monotonic() < deadline, f"not armed within {ARM_TIMEOUT_S:.0f} s: {result}"
        await asyncio.sleep(1.0)
    if family == "ardupilot":
        result = await send_command(link, target_system=sysid, target_component=1, command=M.MAV_CMD_MISSION_START)
        assert result.accepted, str(result)
    return time.monotonic()


PEER_HOME = Home(lat_deg=HOME.lat_deg, lon_deg=HOME.lon_deg, alt_m=HOME.alt_m)


async def fly_both(peer, sitl, family: str) -> tuple[float, float]:
    """The mission on the firmware and on a personality at the same home, both at once: the same items
    must be reached in the same order; the (firmware, ours) time from the first waypoint to the last."""
    fleet = sitl("--count", "1", "--autopilot", family, "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}",
                 count=1)
    real, ours = await asyncio.gather(fly(peer.url, peer.sysid, family),
                                      fly(f"udpout:127.0.0.1:{fleet.base_port}", 1, family))
    assert [seq for seq, _ in ours] == [seq for seq, _ in real]
    span = [pair[-1][1] - pair[-3][1] for pair in (real, ours)]  # the three waypoints are the last three items
    print(f"\nreached (seq, s): firmware {real}\n                  ours     {ours}\n"
          f"first to last waypoint: firmware {span[0]:.1f} s, ours {span[1]:.1f} s")
    return span[0], span[1]


@pytest.mark.async_timeout_s(420.0)
async def test_px4_and_its_personality_fly_a_mission_alike(px4, sitl) -> None:
    real_s, ours_s = await fly_both(px4(1, homes=[PEER_HOME])[0], sitl, "px4")
    # PX4 flies a jerk-limited trajectory (MPC_JERK_AUTO) that the personality's acceleration-limited
    # reference lacks: measured 24.7 s against 15.4 s here. A wrong acceptance radius (NAV_ACC_RAD 10
    # instead of the multicopter's 2) took 12.1 s.
    assert 0.55 * real_s <= ours_s <= 1.2 * real_s


@pytest.mark.async_timeout_s(420.0)
async def test_arducopter_and_its_personality_fly_a_mission_alike(arducopter, sitl) -> None:
    real_s, ours_s = await fly_both(arducopter(1, homes=[PEER_HOME])[0], sitl, "ardupilot")
    # ArduCopter shapes its legs with PSC_JERK_XY, which the personality does not: 16.2 s against 11.2 s.
    assert 0.55 * real_s <= ours_s <= 1.2 * real_s
