"""MAVSDK (the ``mavsdk`` wheel: the native library, in process) flies a px4 sitl-fleet vehicle.

It is the pickiest of the standard clients: it waits for AUTOPILOT_VERSION, reads health
from SYS_STATUS bits (GPS, pre-arm check) and HOME_POSITION, sends NaN in unused command
params, reads MIS_TAKEOFF_ALT as a parameter, and starts OFFBOARD right after its first
setpoint, as PX4's commander allows.
"""
from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from typing import Any, TypeVar

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.telemetry import FlightMode, LandedState

from tests.interop.mavsdk_client import STEP_TIMEOUT_S, mavsdk_autopilot

pytestmark = pytest.mark.slow

SPEEDUP = "5"  # MAVSDK streams offboard setpoints at 20 Hz of wall time: 4 Hz of sim time
TAKEOFF_ALT_M = 5.0
TARGET_NED_M = (5.0, 3.0, -8.0)

T = TypeVar("T")


async def first(stream: AsyncIterator[T], condition: Callable[[T], bool]) -> T:
    """The first item of a MAVSDK subscription that satisfies ``condition``."""
    async with asyncio.timeout(STEP_TIMEOUT_S):
        async for item in stream:
            if condition(item):
                return item
    raise AssertionError("subscription ended")


async def fly(port: int) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    async with mavsdk_autopilot(port) as system:
        seen["system_id"] = await system.get_system_id()
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        seen["health"] = await first(telemetry.subscribe_health(), lambda h: (
            h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable))
        await action.set_takeoff_altitude(TAKEOFF_ALT_M)
        seen["takeoff_altitude_m"] = await action.get_takeoff_altitude()
        await action.arm()
        await action.takeoff()
        seen["airborne"] = await first(telemetry.subscribe_position(),
                                       lambda p: p.relative_altitude_m >= TAKEOFF_ALT_M - 0.3)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -TAKEOFF_ALT_M, 0.0))
        await offboard.start()
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
        await offboard.set_position_ned(PositionNedYaw(*TARGET_NED_M, 0.0))
        seen["reached"] = await first(telemetry.subscribe_position_velocity_ned(), lambda pv: (
            abs(pv.position.north_m - TARGET_NED_M[0]) < 0.3 and abs(pv.position.east_m - TARGET_NED_M[1]) < 0.3
            and abs(pv.position.down_m - TARGET_NED_M[2]) < 0.3))
        await offboard.stop()
        await action.land()
        await first(telemetry.subscribe_armed(), lambda armed: not armed)
        seen["landed_state"] = await telemetry.landed_state()
    return seen


def test_mavsdk_arms_takes_off_flies_offboard_and_lands(sitl):
    fleet = sitl("--count", "1", "--speedup", SPEEDUP, count=1)
    seen = asyncio.run(fly(fleet.base_port))
    assert seen["system_id"] == 1
    assert seen["takeoff_altitude_m"] == pytest.approx(TAKEOFF_ALT_M)
    assert seen["landed_state"] == LandedState.ON_GROUND
    assert fleet.process.poll() is None  # the fleet is still serving

