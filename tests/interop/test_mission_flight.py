"""Missions flown to the end by the clients a user has, against a sitl-fleet vehicle of each personality:
MAVSDK's own mission example (upload, arm, start, progress, pause and resume, RTL after the mission)
on PX4, and MAVSDK's raw mission plugin on ArduCopter (home, NAV_TAKEOFF, waypoints, RTL), each
inside a geofence uploaded with MAVSDK's geofence plugin."""
from __future__ import annotations

import asyncio
from typing import Any

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.geofence import FenceType, GeofenceData, Point, Polygon
from mavsdk.plugins.mission import MissionItem, MissionPlan
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.telemetry import FlightMode

from protocol.dialect import mavlink as M
from tests.interop.mavsdk_client import mavsdk_autopilot
from tests.interop.test_mavsdk import first
from tests.interop.test_mission_protocol import HOME_LAT_DEG, HOME_LON_DEG, NAN

pytestmark = pytest.mark.slow

SPEEDUP = "5"
FLIGHT_TIMEOUT_S = 120.0
STEP_DEG = 3e-4  # about 33 m north
SQUARE_DEG = 2e-3  # the inclusion fence: about ±220 m around home


async def upload_fence(system: Any) -> None:
    square = [Point(HOME_LAT_DEG + dlat, HOME_LON_DEG + dlon)
              for dlat, dlon in ((-SQUARE_DEG, -SQUARE_DEG), (-SQUARE_DEG, SQUARE_DEG), (SQUARE_DEG, SQUARE_DEG),
                                 (SQUARE_DEG, -SQUARE_DEG))]
    await GeofenceAsync(system).upload_geofence(GeofenceData([Polygon(square, FenceType.INCLUSION)], []))


async def px4_mission(port: int) -> dict[str, Any]:
    seen: dict[str, Any] = {"progress": [], "modes": []}
    async with mavsdk_autopilot(port) as system:
        mission, action, telemetry = MissionAsync(system), ActionAsync(system), TelemetryAsync(system)
        await first(telemetry.subscribe_health(), lambda h: h.is_global_position_ok and h.is_armable)
        await upload_fence(system)
        items = [MissionItem(HOME_LAT_DEG + STEP_DEG * k, HOME_LON_DEG + (STEP_DEG if k == 2 else 0.0), 10.0, 10.0,
                             True, NAN, NAN, MissionItem.CameraAction.NONE, NAN, NAN, NAN, NAN, NAN,
                             MissionItem.VehicleAction.NONE) for k in (1, 2, 3)]
        await mission.set_return_to_launch_after_mission(True)
        await mission.upload_mission(MissionPlan(items))
        await action.arm()
        await mission.start_mission()
        async with asyncio.timeout(FLIGHT_TIMEOUT_S):
            async for progress in mission.subscribe_mission_progress():
                seen["progress"].append((progress.current, progress.total))
                if progress.current == 1 and "paused" not in seen:
                    await mission.pause_mission()
                    seen["paused"] = await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
                    await asyncio.sleep(1.0)
                    seen["held_m"] = (await telemetry.position()).relative_altitude_m
                    await mission.start_mission()
                if progress.current == progress.total - 1:  # the last waypoint, then the RTL item
                    break
            seen["rtl"] = await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH)
            await first(telemetry.subscribe_armed(), lambda armed: not armed)
        seen["home_distance_m"] = await home_distance_m(telemetry)
    return seen


async def home_distance_m(telemetry: TelemetryAsync) -> float:
    """How far north or south of home (the fleet's origin: one vehicle at 0, 0) the vehicle is, m."""
    position = await first(telemetry.subscribe_position(), lambda p: True)
    return abs(position.latitude_deg - HOME_LAT_DEG) * 111_195.0


async def arm_when_ready(action: ActionAsync) -> None:
    """Arm, again every second while the autopilot refuses (ArduCopter's pre-arm checks pass a little
    after its position estimate)."""
    async with asyncio.timeout(30.0):
        while True:
            try:
                await action.arm()
                return
            except Exception:  # ActionError: COMMAND_DENIED / FAILED until the checks pass
                await asyncio.sleep(1.0)


def raw(seq: int, command: int, lat_deg: float, lon_deg: float, alt_m: float,
        params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, NAN)) -> RawItem:
    return RawItem(seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, int(seq == 0), 1, *params,
                   round(lat_deg * 1e7), round(lon_deg * 1e7), alt_m, M.MAV_MISSION_TYPE_MISSION)


async def copter_mission(port: int) -> dict[str, Any]:
    seen: dict[str, Any] = {"progress": []}
    async with mavsdk_autopilot(port) as system:
        mission_raw, action, telemetry = MissionRawAsync(system), ActionAsync(system), TelemetryAsync(system)
        await upload_fence(system)
        items = [raw(0, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_DEG, HOME_LON_DEG, 0.0),
                 raw(1, M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 10.0),
                 raw(2, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_DEG + STEP_DEG, HOME_LON_DEG, 10.0),
                 raw(3, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_DEG + 2 * STEP_DEG, HOME_LON_DEG, 10.0),
                 raw(4, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0)]
        await mission_raw.upload_mission(items)
        await arm_when_ready(action)
        await mission_raw.start_mission()
        async with asyncio.timeout(FLIGHT_TIMEOUT_S):
            async for progress in mission_raw.subscribe_mission_progress():
                seen["progress"].append((progress.current, progress.total))
                if progress.current >= 4:
                    break
            seen["mode_on_return"] = await telemetry.flight_mode()
            seen["disarmed"] = not await first(telemetry.subscribe_armed(), lambda armed: not armed)
    return seen


def test_mavsdk_mission_example_flies_pauses_resumes_returns_and_lands_on_px4(sitl):
    fleet = sitl("--count", "1", "--autopilot", "px4", "--speedup", SPEEDUP, count=1)
    seen = asyncio.run(px4_mission(fleet.base_port))
    currents = [current for current, _ in seen["progress"]]
    assert currents == sorted(currents) and {0, 1, 2} <= set(currents)  # each item in order, none skipped
    assert seen["held_m"] > 5.0  # paused in the air, in HOLD
    assert seen["home_distance_m"] < 1.0  # returned and landed at home
    assert fleet.process.poll() is None


def test_mavsdk_raw_mission_takes_off_flies_and_returns_on_arducopter(sitl):
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", "--speedup", SPEEDUP, count=1)
    seen = asyncio.run(copter_mission(fleet.base_port))
    currents = [current for current, _ in seen["progress"]]
    assert currents == sorted(currents) and currents[-1] >= 4
    assert seen["mode_on_return"] == FlightMode.MISSION  # ArduCopter's RTL item flies inside AUTO
    assert seen["disarmed"]  # landed, and the mission's end disarmed it
    assert fleet.process.poll() is None
