"""Follow-me over MAVLink: MAVSDK's follow_me plugin and ArduCopter's Follow mode driven with pymavlink.

MAVSDK (PX4's own client) sets FLW_TGT_* with set_config, switches to AUTO.FOLLOW_TARGET with
start(), streams FOLLOW_TARGET with set_target_location() and stops into hold; against the
ArduPilot personality its set_config fails as it does on ArduCopter (no FLW_TGT_*), and start()
flies mode 23 once FOLL_ENABLE is set. A pymavlink client plays a lead vehicle sending its
GLOBAL_POSITION_INT from its own system id, as a second ArduPilot or a tracker would.
"""
from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.plugins.action import ActionError
from mavsdk.asyncio.plugins.follow_me import FollowMeAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.follow_me import Config, FollowMeError, FollowMeResult, TargetLocation
from mavsdk.plugins.telemetry import FlightMode

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic, geodetic_to_enu
from protocol.param_protocol import ParamEncoding
from tests.interop.follow_session import LEAD_SYSID, FollowSession
from tests.interop.mavsdk_client import STEP_TIMEOUT_S, mavsdk_autopilot
from tests.interop.test_mavsdk import first

pytestmark = pytest.mark.slow

SPEEDUP = "2"  # MAVSDK's FOLLOW_TARGET at 5 Hz of wall time is 2.5 Hz of sim time: well within both timeouts
TAKEOFF_ALT_M = 5.0
TARGET_START_ENU_M = np.array([0.0, 20.0, 0.0])  # from home
TARGET_VEL_ENU_MPS = np.array([2.0, 0.0, 0.0])  # east
REPORT_INTERVAL_S = 0.2  # wall
FOLLOW_S = 30.0  # wall: 60 s of sim time


async def vehicle_enu_m(telemetry: TelemetryAsync, home: GeoPoint) -> np.ndarray:
    position = await first(telemetry.subscribe_position(), lambda p: True)
    return geodetic_to_enu(position.latitude_deg, position.longitude_deg, position.absolute_altitude_m,
                           home).reshape(3)


async def airborne(system) -> tuple[TelemetryAsync, ActionAsync, GeoPoint]:
    """Armed (retried until the autopilot's pre-arm checks pass) and hovering at TAKEOFF_ALT_M; its home,
    where it stood."""
    telemetry, action = TelemetryAsync(system), ActionAsync(system)
    await telemetry.set_rate_position(10.0)  # ArduPilot streams nothing unasked
    start = await first(telemetry.subscribe_position(), lambda p: True)
    home = GeoPoint(start.latitude_deg, start.longitude_deg, start.absolute_altitude_m)
    await action.set_takeoff_altitude(TAKEOFF_ALT_M)
    async with asyncio.timeout(STEP_TIMEOUT_S):
        while True:
            try:
                await action.arm()
                break
            except ActionError:
                await asyncio.sleep(0.5)
    await action.takeoff()
    await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m >= TAKEOFF_ALT_M - 0.3)
    return telemetry, action, home


async def walk_target(follow_me: FollowMeAsync, telemetry: TelemetryAsync, home: GeoPoint,
                      seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Stream a target walking east at 2 m/s (in sim time) for ``seconds`` of wall time; (target, vehicle) at the end."""
    start = time.monotonic()
    while True:
        elapsed = (time.monotonic() - start) * float(SPEEDUP)
        target = TARGET_START_ENU_M + TARGET_VEL_ENU_MPS * elapsed
        lat, lon, alt = enu_to_geodetic(target, home)
        north, east = TARGET_VEL_ENU_MPS[1], TARGET_VEL_ENU_MPS[0]
        await follow_me.set_target_location(TargetLocation(float(lat), float(lon), float(alt), north, east, 0.0))
        if time.monotonic() - start >= seconds:
            return target, await vehicle_enu_m(telemetry, home)
        await asyncio.sleep(REPORT_INTERVAL_S)


async def px4_follow_me(port: int) -> dict:
    seen: dict = {}
    async with mavsdk_autopilot(port) as system:
        telemetry, action, home = await airborne(system)
        follow_me, param = FollowMeAsync(system), ParamAsync(system)
        seen["default_config"] = await follow_me.get_config()
        await follow_me.set_config(Config(follow_height_m=10.0, follow_distance_m=6.0, responsiveness=0.1,
                                          altitude_mode=Config.FollowAltitudeMode.CONSTANT,
                                          max_tangential_vel_m_s=5.0, follow_angle_deg=180.0))
        seen["FLW_TGT_DST"] = await param.get_param_float("FLW_TGT_DST")
        seen["FLW_TGT_HT"] = await param.get_param_float("FLW_TGT_HT")
        await follow_me.start()
        seen["mode"] = await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.FOLLOW_ME)
        seen["target"], seen["vehicle"] = await walk_target(follow_me, telemetry, home, FOLLOW_S)
        await follow_me.stop()
        seen["stopped"] = await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        await action.land()
        await first(telemetry.subscribe_armed(), lambda armed: not armed)
    return seen


def test_mavsdk_follow_me_on_px4_sits_behind_the_target_at_the_configured_distance_and_height(sitl):
    fleet = sitl("--count", "1", "--speedup", SPEEDUP, count=1)
    seen = asyncio.run(px4_follow_me(fleet.base_port))
    default = seen["default_config"]
    assert (default.follow_height_m, default.follow_distance_m, default.follow_angle_deg) == (8.0, 8.0, 180.0)
    assert (seen["FLW_TGT_DST"], seen["FLW_TGT_HT"]) == (6.0, 10.0)
    offset = seen["vehicle"] - seen["target"]
    # Behind a target walking east is west of it; height FLW_TGT_HT above home (altitude mode 0).
    np.testing.assert_allclose(offset[:2], [-6.0, 0.0], atol=1.5)
    assert offset[2] == pytest.approx(10.0, abs=1.0)


async def ardupilot_follow_me(port: int) -> dict:
    seen: dict = {}
    async with mavsdk_autopilot(port) as system:
        telemetry, action, home = await airborne(system)
        follow_me, param = FollowMeAsync(system), ParamAsync(system)
        with pytest.raises(FollowMeError) as refused:
            await follow_me.set_config(Config(follow_height_m=12.0))  # MAVSDK sets only what differs
        seen["set_config"] = refused.value.result
        await param.set_param_int("FOLL_ENABLE", 1)
        hover = await vehicle_enu_m(telemetry, home)
        await follow_me.start()
        seen["mode"] = await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.FOLLOW_ME)
        with pytest.raises(FollowMeError) as not_active:
            await follow_me.set_target_location(TargetLocation(home.lat_deg, home.lon_deg, home.alt_m, 0.0, 0.0, 0.0))
        seen["set_target_location"] = not_active.value.result
        await asyncio.sleep(5.0)
        seen["drift_m"] = float(np.linalg.norm(await vehicle_enu_m(telemetry, home) - hover))
        await action.land()
        await first(telemetry.subscribe_armed(), lambda armed: not armed)
    return seen


def test_mavsdk_follow_me_on_ardupilot_is_refused_as_on_arducopter(sitl):
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", "--speedup", SPEEDUP, count=1)
    seen = asyncio.run(ardupilot_follow_me(fleet.base_port))
    assert seen["set_config"] == FollowMeResult.SET_CONFIG_FAILED  # no FLW_TGT_* on ArduCopter
    # start() switches to mode 23 (FOLL_ENABLE set), but MAVSDK's plugin counts itself active only in PX4's
    # AUTO.FOLLOW_TARGET and sends no target: the vehicle holds where it was.
    assert seen["mode"] == FlightMode.FOLLOW_ME
    assert seen["set_target_location"] == FollowMeResult.NOT_ACTIVE
    assert seen["drift_m"] < 0.5


def test_arducopter_follow_mode_flies_after_a_lead_vehicles_global_position_int(sitl):
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", "--speedup", SPEEDUP, count=1)
    s = FollowSession(f"udpout:127.0.0.1:{fleet.base_port}", sysid=1, speedup=float(SPEEDUP),
                      encoding=ParamEncoding.C_CAST)
    guided = s.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    assert guided == M.MAV_RESULT_ACCEPTED
    follow = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 23)
    assert s.command(M.MAV_CMD_DO_SET_MODE, *follow) == M.MAV_RESULT_FAILED  # FOLL_ENABLE is 0
    s.pump(STEP_TIMEOUT_S, lambda m: m.get_type() == "STATUSTEXT" and m.text == "Set FOLL_ENABLE = 1")
    s.arm()
    assert s.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == M.MAV_RESULT_ACCEPTED
    s.pump(STEP_TIMEOUT_S, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 9_700)
    for name, value in (("FOLL_ENABLE", 1), ("FOLL_SYSID", LEAD_SYSID), ("FOLL_OFS_X", -12.0),
                        ("FOLL_OFS_Y", 0.0), ("FOLL_OFS_Z", -10.0)):
        s.set_param(name, value)
    s.walk_lead(np.array([20.0, 20.0, 0.0]), np.array([1.0, 1.0, 0.0]))
    assert s.command(M.MAV_CMD_DO_SET_MODE, *follow) == M.MAV_RESULT_ACCEPTED
    s.pump(FOLLOW_S / 2)
    offset = s.vehicle_enu_m() - s.lead_enu_m
    # 12 m south of the lead (FOLL_OFS_X -12, NED), 10 m above it (FOLL_OFS_Z -10, FOLL_ALT_TYPE relative).
    np.testing.assert_allclose(offset, [0.0, -12.0, 10.0], atol=1.0)
    s.silence_lead()  # 3 s later (AP_FOLLOW_TIMEOUT) the vehicle stops and holds
    s.pump(3.0 / float(SPEEDUP) + 2.0)
    stopped = s.vehicle_enu_m()
    s.pump(3.0)
    assert np.linalg.norm(s.vehicle_enu_m() - stopped) < 0.3
    assert s.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
