"""``sitl-fleet --signing-key``: a real subprocess, ground stations with, without and with the wrong key."""
import asyncio
import socket

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, position_target_type_mask
from protocol.link import Link, open_link
from protocol.modes import px4_custom_mode
from protocol.signing import SigningConfig
from sitl_sim.cli import main as sitl_main
from sitl_sim.fleet import FleetConfig, SitlFleet
from tests.fleet_process import GcsClient, sim_sleep, sitl_fleet

SPEEDUP = 5
KEY = bytes(range(1, 33))
OWNER = SigningConfig(key=KEY, link_id=1)
# Signs with another key but reads everything (a listener that lacks the key would hear nothing).
WRONG_KEY = SigningConfig(key=bytes(32), link_id=2, allow_unsigned=frozenset(M.mavlink_map))
POS_ONLY = position_target_type_mask(position=True, velocity=False, acceleration=False, yaw=False, yaw_rate=False)
# STABILIZED: a mode PX4 takes on the ground (not AUTO.LOITER, which it refuses there).
LOITER, STABILIZED, OFFBOARD = (px4_custom_mode(name) for name in ("AUTO.LOITER", "STABILIZED", "OFFBOARD"))


@pytest.fixture(scope="module")
def signed_fleet():
    with sitl_fleet("--count", "3", "--speedup", str(SPEEDUP), "--signing-key", KEY.hex(), count=3) as (proc, base):
        yield proc, base


def run(coro):
    return asyncio.run(coro)


def msg_id(frame: bytes) -> int:
    return int.from_bytes(frame[7:10], "little")


def arm_command(sysid: int, arm: bool = True) -> M.MAVLink_command_long_message:
    return M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, float(arm), 0, 0, 0, 0, 0, 0)


async def read_param(client: GcsClient, name: str) -> float:
    reply = client.link.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, 3.0)
    client.link.send(M.MAVLink_param_request_read_message(client.sysid, 1, name.encode(), -1))
    return (await reply).param_value


async def statustext(client: GcsClient, text: str) -> None:
    """Return once the vehicle has said ``text`` (a STATUSTEXT that starts so), already or within 3 s."""
    if not any(t.startswith(text) for t in client.statustexts()):
        await client.wait("STATUSTEXT", lambda m: m.text.startswith(text), timeout_s=3.0)


async def stream_setpoints(link: Link, sysid: int, sim_seconds: float, rate_hz: float = 10.0) -> None:
    for _ in range(int(sim_seconds * rate_hz)):
        link.send(M.MAVLink_set_position_target_local_ned_message(0, sysid, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY,
                                                                  0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0))
        await asyncio.sleep(1.0 / rate_hz / SPEEDUP)


async def offboard_result(owner: GcsClient) -> int:
    return (await owner.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)).result


async def assert_cannot_command(intruder: GcsClient, base: int) -> None:
    """Every state-changing message from ``intruder`` is ignored; reading still works."""
    sysid = intruder.sysid
    assert intruder.latest("HEARTBEAT").autopilot == M.MAV_AUTOPILOT_PX4  # it sees the vehicle
    assert await read_param(intruder, "COM_OF_LOSS_T") == pytest.approx(1.0)  # and reads its parameters
    link = intruder.link
    link.send(arm_command(sysid))
    link.send(M.MAVLink_set_mode_message(sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, STABILIZED))
    link.send(M.MAVLink_param_set_message(sysid, 1, b"COM_OF_LOSS_T", 4.0, M.MAV_PARAM_TYPE_REAL32))
    link.send(M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                             M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0))
    await stream_setpoints(link, sysid, 1.5)
    owner = await GcsClient.connect(base + sysid - 1, sysid=sysid, signing=OWNER)
    try:
        # The intruder's setpoint stream ended just now, well within COM_OF_LOSS_T: had the vehicle
        # taken it, OFFBOARD would be accepted armed (disarmed PX4 takes any mode, streamed or not).
        assert (await owner.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
        assert await offboard_result(owner) == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert (await owner.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)).result == M.MAV_RESULT_ACCEPTED
        await sim_sleep(intruder, 1.0)
        assert [ack.result for ack in intruder.by_type["COMMAND_ACK"]] == [  # the owner's, none its own
            M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_ACCEPTED]
        assert len(intruder.by_type["PARAM_VALUE"]) == 1  # only the answer to the read
        beat = intruder.latest("HEARTBEAT")
        assert not beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and beat.custom_mode == LOITER
        assert await read_param(owner, "COM_OF_LOSS_T") == pytest.approx(1.0)
        await statustext(intruder, "Signing: rejected")
    finally:
        await owner.close()


def test_an_unsigned_client_sees_the_vehicle_but_cannot_command_it(signed_fleet):
    async def body():
        intruder = await GcsClient.connect(signed_fleet[1], sysid=1)  # its unsigned HEARTBEAT is read-only
        try:
            await assert_cannot_command(intruder, signed_fleet[1])
        finally:
            await intruder.close()
    run(body())


def test_a_client_with_the_wrong_key_cannot_command_it(signed_fleet):
    async def body():
        intruder = await GcsClient.connect(signed_fleet[1] + 1, sysid=2, signing=WRONG_KEY)
        try:
            await assert_cannot_command(intruder, signed_fleet[1])
        finally:
            await intruder.close()
    run(body())


def test_a_signed_client_commands_and_a_replayed_arm_is_ignored(signed_fleet):
    async def body():
        owner = await GcsClient.connect(signed_fleet[1] + 2, sysid=3, signing=OWNER)
        captured: list[bytes] = []
        try:
            owner.link.packet_tap = lambda direction, frame: captured.append(frame) if direction == "tx" else None
            assert (await owner.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
            owner.link.packet_tap = None
            arm_frame = next(f for f in captured if msg_id(f) == M.MAVLINK_MSG_ID_COMMAND_LONG)
            await owner.wait("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            assert (await owner.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)).result == M.MAV_RESULT_ACCEPTED
            await owner.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            acks = len(owner.by_type["COMMAND_ACK"])

            owner.link.send_bytes(arm_frame)  # the captured ARM, signed with the right key, replayed
            await sim_sleep(owner, 2.0)
            assert len(owner.by_type["COMMAND_ACK"]) == acks
            assert not owner.latest("HEARTBEAT").base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            await statustext(owner, "Signing: rejected 1 unsigned/bad packets")

            # The same messages the intruders sent do take effect when signed.
            link = owner.link
            changed = owner.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T")
            link.send(M.MAVLink_param_set_message(3, 1, b"COM_OF_LOSS_T", 4.0, M.MAV_PARAM_TYPE_REAL32))
            assert (await changed).param_value == pytest.approx(4.0)
            link.send(M.MAVLink_set_mode_message(3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, STABILIZED))
            await owner.wait("HEARTBEAT", lambda m: m.custom_mode == STABILIZED)
            await stream_setpoints(link, 3, 1.5)
            assert await offboard_result(owner) == M.MAV_RESULT_ACCEPTED
            await owner.wait("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD)
        finally:
            await owner.close()
    run(body())


def _free_tcp_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_udp_and_tcp_links_of_a_vehicle_share_one_replay_window():
    async def body():
        fleet = SitlFleet(FleetConfig(initial_positions_m=np.zeros((1, 3)), origin=GeoPoint(47.0, 8.0, 400.0),
                                      autopilots=("px4",), base_port=free_udp_base(1),
                                      tcp_base_port=_free_tcp_port(), signing_key=KEY))
        await fleet.open()
        captured: list[bytes] = []
        udp_link, tcp_link = fleet.links
        try:
            gcs = await open_link(f"udpout:127.0.0.1:{fleet.config.base_port}", source_system=255,
                                  source_component=190, signing=OWNER,
                                  packet_tap=lambda direction, frame: captured.append(frame))
            ack = gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK", 2.0)
            gcs.send(arm_command(1, arm=False))
            await ack
            replayer = await open_link(f"tcp:127.0.0.1:{fleet.config.tcp_base_port}", source_system=255,
                                       source_component=190)
            replayer.send_bytes(captured[0])
            async with asyncio.timeout(2.0):
                while tcp_link.stats.signing_rejects == 0:
                    await asyncio.sleep(0.01)
            assert tcp_link.stats.rx_packets == 0
            assert "signing rejected 1 packets" in fleet.summary()
            await gcs.aclose()
            await replayer.aclose()
        finally:
            await fleet.close()
    run(body())


@pytest.mark.parametrize("key, message", [
    ("ab" * 31, "has 64 digits, this one has 62"),
    ("/no/such/key", "no such key file"),
    ("", "empty signing key"),
])
def test_a_bad_signing_key_exits_2_with_one_line(key, message, capsys):
    with pytest.raises(SystemExit) as info:
        sitl_main(["--signing-key", key])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err
    assert "ab" * 31 not in err  # the key itself is never printed
