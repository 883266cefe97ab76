"""The SITL vehicle over real UDP sockets: a sitl-fleet subprocess and a test GCS."""
import asyncio
import math
import os
import random

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.frames import position_target_type_mask
from protocol.modes import copter_mode_number, px4_custom_mode
from protocol.param_protocol import ParamEncoding, fetch_all_params, set_param
from tests.fleet_process import GcsClient, sim_sleep, sitl_fleet

SPEEDUP = 5  # setpoint streams paced by wall-clock sleeps: keep gaps far from the 1 s failsafe under load
PX4_COUNT = 6
POS_ONLY = position_target_type_mask(position=True, velocity=False, acceleration=False, yaw=False, yaw_rate=False)
VEL_ONLY = position_target_type_mask(position=False, velocity=True, acceleration=False, yaw=False, yaw_rate=False)


@pytest.fixture(scope="module")
def px4_fleet():
    # Ready at once: these tests arm as soon as they connect; the boot has tests/sitl_sim/test_boot.py.
    with sitl_fleet("--count", str(PX4_COUNT), "--speedup", str(SPEEDUP), "--boot", "instant",
                    count=PX4_COUNT) as (proc, base):
        yield proc, base


@pytest.fixture(scope="module")
def ardupilot_fleet():
    with sitl_fleet("--count", "5", "--speedup", str(SPEEDUP), "--autopilot", "ardupilot", "--boot", "instant",
                    count=5) as (proc, base):
        yield proc, base


def run(coro):
    return asyncio.run(coro)


async def connect(base: int, index: int) -> GcsClient:
    return await GcsClient.connect(base + index, sysid=1 + index)


def local_target(client: GcsClient, mask: int, pos=(0, 0, 0), vel=(0, 0, 0)) -> None:
    client.link.send(M.MAVLink_set_position_target_local_ned_message(
        0, client.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask, *pos, *vel, 0, 0, 0, 0, 0))


async def stream_targets(client: GcsClient, sim_seconds: float, mask: int, pos=(0, 0, 0), vel=(0, 0, 0),
                         rate_hz: float = 10.0) -> None:
    """Send the target at ``rate_hz`` of vehicle time for ``sim_seconds`` of vehicle time."""
    for _ in range(int(sim_seconds * rate_hz)):
        local_target(client, mask, pos, vel)
        await asyncio.sleep(1.0 / rate_hz / SPEEDUP)


async def arm_and_take_off(client: GcsClient, altitude_m: float = 10.0) -> None:
    home = await client.wait("HOME_POSITION")
    assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
    ack = await client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, home.altitude / 1000 + altitude_m)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    await client.wait("HEARTBEAT", lambda m: m.custom_mode == px4_custom_mode("AUTO.LOITER"), timeout_s=10)


def test_heartbeat_is_one_hertz_of_vehicle_time(px4_fleet):
    async def body():
        client = await connect(px4_fleet[1], 0)
        try:
            await sim_sleep(client, 10.0)
            beats = client.by_type["HEARTBEAT"]
            times = [m.time_boot_ms for m in client.by_type["LOCAL_POSITION_NED"]]
            span_s = (times[-1] - times[0]) / 1000
            assert beats[0].type == M.MAV_TYPE_QUADROTOR and beats[0].autopilot == M.MAV_AUTOPILOT_PX4
            assert beats[0].get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1
            assert len(beats) / span_s == pytest.approx(1.0, abs=0.25)
        finally:
            await client.close()
    run(body())


def test_commands_get_exactly_one_ack_with_the_right_result(px4_fleet):
    async def body():
        client = await connect(px4_fleet[1], 1)
        try:
            assert (await client.command(42424)).result == M.MAV_RESULT_UNSUPPORTED
            assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 7)).result == M.MAV_RESULT_DENIED
            # PX4 takes a takeoff disarmed too: AUTO.TAKEOFF waits for the arming (Commander, Navigator).
            assert (await client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 500)).result \
                == M.MAV_RESULT_ACCEPTED
            beat = await client.wait("HEARTBEAT", lambda m: m.custom_mode == px4_custom_mode("AUTO.TAKEOFF"))
            assert not beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            await arm_and_take_off(client)
            refused = await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            assert refused.result == M.MAV_RESULT_TEMPORARILY_REJECTED
            await sim_sleep(client, 0.5)
            assert any("not landed" in text for text in client.statustexts())
            assert (await client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)).result \
                == M.MAV_RESULT_ACCEPTED
            version = await client.wait("AUTOPILOT_VERSION")
            assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            assert (await client.command(M.MAV_CMD_NAV_LAND)).result == M.MAV_RESULT_ACCEPTED
            await client.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout_s=10)
            await sim_sleep(client, 1.0)
            acks = [(m.command, m.result) for m in client.by_type["COMMAND_ACK"]]
            assert len(acks) == 8, acks
            assert client.latest("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
        finally:
            await client.close()
    run(body())


def test_forced_disarm_in_flight(px4_fleet):
    async def body():
        client = await connect(px4_fleet[1], 2)
        try:
            await arm_and_take_off(client, 5.0)
            ack = await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            await client.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        finally:
            await client.close()
    run(body())


def test_set_message_interval_changes_the_rate(px4_fleet):
    async def body():
        client = await connect(px4_fleet[1], 3)
        try:
            ack = await client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 25_000)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            await sim_sleep(client, 0.5)
            first = len(client.by_type["ATTITUDE"])
            t0 = client.latest("ATTITUDE").time_boot_ms
            await sim_sleep(client, 4.0)
            count = len(client.by_type["ATTITUDE"]) - first
            span_s = (client.latest("ATTITUDE").time_boot_ms - t0) / 1000
            assert count / span_s == pytest.approx(40.0, rel=0.1)
            assert (await client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000)).result == M.MAV_RESULT_DENIED
        finally:
            await client.close()
    run(body())


def test_parameter_list_and_set_round_trip(px4_fleet):
    async def body():
        client = await connect(px4_fleet[1], 4)
        try:
            params = await fetch_all_params(client.link, target_system=client.sysid, target_component=1)
            assert params["COM_OF_LOSS_T"] == pytest.approx(1.0)
            assert params["BS_LAMBDA7"] == pytest.approx(12.0)
            assert await set_param(client.link, target_system=client.sysid, target_component=1,
                                   name="COM_OF_LOSS_T", value=2.5) == pytest.approx(2.5)
            # Out of bounds: refused, the old value echoed back.
            assert await set_param(client.link, target_system=client.sysid, target_component=1,
                                   name="MPC_TILTMAX_AIR", value=500.0) == pytest.approx(35.0)
            again = await fetch_all_params(client.link, target_system=client.sysid, target_component=1)
            assert again["COM_OF_LOSS_T"] == pytest.approx(2.5)
        finally:
            await client.close()
    run(body())


def test_offboard_needs_a_stream_then_tracks_position_and_failsafes(px4_fleet):
    async def body():
        client = await connect(px4_fleet[1], 5)
        try:
            offboard = px4_custom_mode("OFFBOARD")
            # Disarmed, PX4 takes any mode as the user's intention, OFFBOARD without setpoints too;
            # armed, only one that can run.
            assert (await client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)).result \
                == M.MAV_RESULT_ACCEPTED
            await client.wait("HEARTBEAT", lambda m: m.custom_mode == offboard)
            assert (await client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3)).result \
                == M.MAV_RESULT_ACCEPTED  # POSCTL
            await arm_and_take_off(client)
            refused = await client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
            assert refused.result == M.MAV_RESULT_TEMPORARILY_REJECTED
            target = (8.0, -6.0, -12.0)  # NED, relative to home
            await stream_targets(client, 1.5, POS_ONLY, pos=target)
            ack = await client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            await stream_targets(client, 15.0, POS_ONLY, pos=target)
            pos = client.latest("LOCAL_POSITION_NED")
            assert client.latest("HEARTBEAT").custom_mode == offboard
            assert np.linalg.norm(np.array([pos.x, pos.y, pos.z]) - target) < 0.5
            # Stop streaming: hold (AUTO.LOITER) after COM_OF_LOSS_T, then land.
            await client.wait("HEARTBEAT", lambda m: m.custom_mode == px4_custom_mode("AUTO.LOITER"), timeout_s=5)
            await client.wait("HEARTBEAT", lambda m: m.custom_mode == px4_custom_mode("AUTO.LAND"), timeout_s=5)
            assert any("offboard lost" in text for text in client.statustexts())
        finally:
            await client.close()
    run(body())


def test_velocity_only_setpoint_moves_at_that_velocity(ardupilot_fleet):
    async def body():
        client = await connect(ardupilot_fleet[1], 0)
        try:
            assert (await client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                         50_000)).result == M.MAV_RESULT_ACCEPTED
            assert (await client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)).result == M.MAV_RESULT_FAILED
            assert (await client.command(M.MAV_CMD_DO_SET_MODE, 1, 4)).result == M.MAV_RESULT_ACCEPTED
            assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
            assert (await client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)).result == M.MAV_RESULT_ACCEPTED
            await client.wait("LOCAL_POSITION_NED", lambda m: m.z < -9.8, timeout_s=10)
            await stream_targets(client, 8.0, VEL_ONLY, vel=(2.0, 1.0, 0.0))
            pos = client.latest("LOCAL_POSITION_NED")
            assert (pos.vx, pos.vy) == (pytest.approx(2.0, abs=0.05), pytest.approx(1.0, abs=0.05))
            # ArduCopter stops a velocity target that is not refreshed within GUID_TIMEOUT (3 s).
            await sim_sleep(client, 9.0)
            pos = client.latest("LOCAL_POSITION_NED")
            assert math.hypot(pos.vx, pos.vy) < 0.1
        finally:
            await client.close()
    run(body())


def test_arming_refused_in_a_mode_that_cannot_arm(ardupilot_fleet):
    async def body():
        client = await connect(ardupilot_fleet[1], 1)
        try:
            assert (await client.command(M.MAV_CMD_DO_SET_MODE, 1, 9)).result == M.MAV_RESULT_ACCEPTED  # LAND
            assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_FAILED
            assert (await client.command(M.MAV_CMD_DO_SET_MODE, 1, 77)).result == M.MAV_RESULT_FAILED  # no such mode
            beat = await client.wait("HEARTBEAT", lambda m: m.custom_mode == 9)
            assert "No such mode 77" in client.statustexts()  # sent right after its ACK
            assert not beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert any("armable" in text for text in client.statustexts())
        finally:
            await client.close()
    run(body())


def test_garbage_neither_crashes_nor_changes_state(ardupilot_fleet):
    async def body():
        client = await connect(ardupilot_fleet[1], 2)
        try:
            rng = random.Random(7)
            valid = M.MAVLink_command_long_message(client.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                   1, 0, 0, 0, 0, 0, 0).pack(client.link.mav)
            nan_target = M.MAVLink_set_position_target_local_ned_message(
                0, client.sysid, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, math.nan, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0)
            for i in range(3000):
                kind = i % 4
                if kind == 0:
                    client.link.send_bytes(os.urandom(rng.randrange(1, 300)))
                elif kind == 1:
                    client.link.send_bytes(valid[:rng.randrange(1, len(valid))])
                elif kind == 2:
                    flipped = bytearray(valid)
                    flipped[rng.randrange(len(flipped))] ^= 1 << rng.randrange(8)
                    client.link.send_bytes(bytes(flipped))
                else:
                    client.link.send(nan_target)
                if i % 100 == 0:
                    await asyncio.sleep(0)
            await sim_sleep_heartbeats(client, 3)
            beat = client.latest("HEARTBEAT")
            assert beat.custom_mode == 0 and not beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert (await client.command(M.MAV_CMD_DO_SET_MODE, 1, 4)).result == M.MAV_RESULT_ACCEPTED
        finally:
            await client.close()
    run(body())


async def guided_at_ten_metres(client: GcsClient) -> None:
    """ArduCopter: LOCAL_POSITION_NED at 20 Hz, GUIDED, armed, 10 m up."""
    assert (await client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                 50_000)).result == M.MAV_RESULT_ACCEPTED
    assert (await client.command(M.MAV_CMD_DO_SET_MODE, 1, copter_mode_number("GUIDED"))).result \
        == M.MAV_RESULT_ACCEPTED
    assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
    assert (await client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)).result == M.MAV_RESULT_ACCEPTED
    await client.wait("LOCAL_POSITION_NED", lambda m: m.z < -9.8, timeout_s=10)


def _ned(client: GcsClient) -> np.ndarray:
    pos = client.latest("LOCAL_POSITION_NED")
    return np.array([pos.x, pos.y, pos.z])


def test_setpoints_outside_the_fence_are_refused_and_the_radius_is_a_parameter(ardupilot_fleet):
    async def body():
        client = await connect(ardupilot_fleet[1], 3)
        try:
            await guided_at_ten_metres(client)
            # ArduCopter ships its fence off (FENCE_ENABLE, an INT8, C-cast in the float), with 150 m.
            for name, value, kind in (("FENCE_ENABLE", 1, M.MAV_PARAM_TYPE_INT8),
                                      ("FENCE_RADIUS", 2000.0, M.MAV_PARAM_TYPE_REAL32)):
                assert await set_param(client.link, target_system=client.sysid, target_component=1, name=name,
                                       value=value, param_type=kind, encoding=ParamEncoding.C_CAST) \
                    == pytest.approx(value)
            inside = (20.0, 0.0, -10.0)
            await stream_targets(client, 8.0, POS_ONLY, pos=inside)
            assert np.linalg.norm(_ned(client) - inside) < 0.5
            await stream_targets(client, 3.0, POS_ONLY, pos=(2500.0, 0.0, -10.0))  # FENCE_RADIUS is 2000 m
            assert np.linalg.norm(_ned(client) - inside) < 0.5
            refusals = [t for t in client.statustexts() if t.startswith("Target outside fence")]
            assert refusals and refusals[0] == "Target outside fence: 2500 m from home > 2000"
            assert len(refusals) <= 4  # 30 refused setpoints, said about once a second
            # A 30 m fence (ArduCopter's smallest): a 35 m target is outside now, a 25 m one inside.
            assert await set_param(client.link, target_system=client.sysid, target_component=1,
                                   name="FENCE_RADIUS", value=30.0) == pytest.approx(30.0)
            assert await set_param(client.link, target_system=client.sysid, target_component=1,
                                   name="FENCE_RADIUS", value=15.0) == pytest.approx(30.0)  # below its 30 m minimum
            await stream_targets(client, 2.0, POS_ONLY, pos=(35.0, 0.0, -10.0))
            assert np.linalg.norm(_ned(client) - inside) < 0.5
            assert client.statustexts()[-1] == "Target outside fence: 35 m from home > 30"
            await stream_targets(client, 8.0, POS_ONLY, pos=(20.0, 15.0, -10.0))
            assert np.linalg.norm(_ned(client) - (20.0, 15.0, -10.0)) < 0.5
        finally:
            await client.close()
    run(body())


def test_an_ardupilot_vehicle_that_stops_hearing_its_gcs_lands(ardupilot_fleet):
    async def body():
        client = await connect(ardupilot_fleet[1], 4)
        try:
            await guided_at_ten_metres(client)
            held = (5.0, 5.0, -10.0)
            await stream_targets(client, 6.0, POS_ONLY, pos=held)
            assert np.linalg.norm(_ned(client) - held) < 0.5
            client.answer_heartbeats = False  # the last one went out less than a second ago
            await sim_sleep(client, 3.0)  # FS_GCS_TIMEOUT is 5 s
            assert client.latest("HEARTBEAT").custom_mode == copter_mode_number("GUIDED")
            land = copter_mode_number("LAND")
            await client.wait("HEARTBEAT", lambda m: m.custom_mode == land, timeout_s=5)
            assert "GCS Failsafe" in client.statustexts()
            await sim_sleep(client, 2.0)  # a failsafe landing first holds for 4 s
            assert np.linalg.norm(_ned(client) - held) < 0.5
            client.answer_heartbeats = True
            await client.wait("STATUSTEXT", lambda m: m.text == "GCS Failsafe Cleared", timeout_s=5)
            await client.wait("LOCAL_POSITION_NED", lambda m: m.z > -9.0, timeout_s=10)  # descending
            assert client.latest("HEARTBEAT").custom_mode == land
        finally:
            await client.close()
    run(body())


async def sim_sleep_heartbeats(client: GcsClient, beats: int) -> None:
    for _ in range(beats):
        count = len(client.by_type["HEARTBEAT"])
        await client.wait("HEARTBEAT", lambda m, c=count: len(client.by_type["HEARTBEAT"]) > c)
