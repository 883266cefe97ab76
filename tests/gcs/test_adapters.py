"""Vehicles and adapters against an in-process SITL fleet over real UDP sockets.

The fleet (``sitl_sim.fleet.SitlFleet``) runs in the test's event loop, sped up, so each
sequence (PX4 OFFBOARD climb, ArduCopter GUIDED takeoff, landing, refusals) takes well under
a second of wall time.
"""
from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Callable, Coroutine
from typing import Any

import numpy as np
import pytest

from gcs.adapters import (ArduCopterAdapter, CommandRefused, FlightSettings, Px4Adapter, UnsupportedAutopilot,
                          adapter_for, climb_source)
from gcs.demo import free_udp_base
from gcs.vehicles import SETPOINT_TYPE_MASK, DuplicateSystemId, Fleet, NoHeartbeat, Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, TypeMask, enu_to_geodetic
from sitl_sim.fleet import FleetConfig, SitlFleet

ORIGIN = GeoPoint(lat_deg=53.567, lon_deg=10.106, alt_m=10.0)
SPEEDUP = 20.0
TEST_TIMEOUT_S = 30.0
Z_D_M = 5.0


def run(coro: Coroutine[Any, Any, None]) -> None:
    async def limited() -> None:
        async with asyncio.timeout(TEST_TIMEOUT_S):
            await coro
    asyncio.run(limited())


@contextlib.asynccontextmanager
async def sitl(autopilots: tuple[str, ...], positions_m: list[list[float]]) -> AsyncIterator[SitlFleet]:
    """A sped-up SITL fleet in this event loop, on free loopback ports."""
    config = FleetConfig(initial_positions_m=np.array(positions_m, float), origin=ORIGIN, autopilots=autopilots,
                         base_port=free_udp_base(len(autopilots)), speedup=SPEEDUP)
    fleet = SitlFleet(config)
    await fleet.open()
    stop = asyncio.Event()
    task = asyncio.get_running_loop().create_task(fleet.run(stop))
    try:
        yield fleet
    finally:
        stop.set()
        await task
        await fleet.close()


def urls(fleet: SitlFleet) -> list[str]:
    return [f"udpout:127.0.0.1:{fleet.config.base_port + i}" for i in range(len(fleet.endpoints))]


async def connect(sim: SitlFleet, **kwargs: Any) -> Fleet:
    return await Fleet.connect(urls(sim), fleet_origin=ORIGIN, heartbeat_timeout_s=5.0, **kwargs)


@pytest.mark.parametrize("family, adapter_class, external_mode", [
    ("px4", Px4Adapter, "OFFBOARD"), ("ardupilot", ArduCopterAdapter, "GUIDED")])
def test_take_off_hold_and_land(family, adapter_class, external_mode):
    async def body() -> None:
        async with sitl((family, family), [[0.0, 0.0, 0.0], [30.0, -20.0, 0.0]]) as sim:
            async with await connect(sim) as fleet:
                adapters = [adapter_for(v) for v in fleet]
                assert all(type(a) is adapter_class for a in adapters)
                for a in adapters:
                    await a.prepare()
                # Each vehicle's local origin is its own home, yet both land in one fleet frame.
                pos, _ = fleet.state()
                np.testing.assert_allclose(pos, [[0.0, 0.0, 0.0], [30.0, -20.0, 0.0]], atol=0.05)
                await asyncio.gather(*(a.take_off(Z_D_M) for a in adapters))
                for a, v in zip(adapters, fleet):
                    assert a.mode == external_mode and v.armed
                    assert abs(v.pos_m[2] - Z_D_M) <= a.settings.altitude_tolerance_m
                await asyncio.gather(*(a.land() for a in adapters))
                assert not any(v.armed for v in fleet)
                assert all(a.mode == a.land_mode for a in adapters)
    run(body())


def test_px4_refusal_names_the_result_and_the_vehicles_reason():
    async def body() -> None:
        async with sitl(("px4",), [[0.0, 0.0, 0.0]]) as sim:
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                with pytest.raises(CommandRefused) as info:
                    await adapter.set_mode("OFFBOARD")  # no setpoint stream yet
                message = str(info.value)
                assert "MAV_RESULT_TEMPORARILY_REJECTED" in message
                assert "Offboard denied" in message
                assert fleet[0].name in message
    run(body())


def test_ardupilot_falls_back_to_request_data_stream():
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]]) as sim:
            sim.endpoints[0]._set_interval = lambda msg_id, interval_us: M.MAV_RESULT_UNSUPPORTED  # an old ArduPilot
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                assert fleet[0].local_position is not None and fleet[0].pos_m is not None
                assert sim.autopilots[0].params["SR0_POSITION"] == 40
    run(body())


def test_bind_skips_other_components_and_detects_duplicate_system_ids():
    async def body() -> None:
        async with sitl(("px4", "px4"), [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]) as sim:
            url = urls(sim)[0]
            with pytest.raises(DuplicateSystemId, match=f"system id 1 answers on both {url} and {url}"):
                await Fleet.connect([url, url], fleet_origin=ORIGIN, heartbeat_timeout_s=5.0)
            with pytest.raises(NoHeartbeat, match=r"from autopilot system 7 .*heard system 1 instead"):
                await Fleet.connect([url], fleet_origin=ORIGIN, expected_system_ids=[7], heartbeat_timeout_s=1.5)
    run(body())


def test_a_silent_link_is_named():
    async def body() -> None:
        url = f"udpout:127.0.0.1:{free_udp_base(1)}"
        with pytest.raises(NoHeartbeat, match=f"^no autopilot heartbeat on {url} after 0.5 s$"):
            await Fleet.connect([url], fleet_origin=ORIGIN, heartbeat_timeout_s=0.5)
    run(body())


# ----- vehicles without a network: crafted messages -----

class _Recorder:
    """Stands in for a link: keeps what is sent."""

    def __init__(self) -> None:
        self.sent: list[Any] = []

    def send(self, msg: Any) -> None:
        self.sent.append(msg)


def _received(msg: Any, system: int, component: int = M.MAV_COMP_ID_AUTOPILOT1) -> Any:
    """``msg`` as the link would deliver it from ``system``/``component``."""
    mav = M.MAVLink(None, srcSystem=system, srcComponent=component)
    return mav.decode(bytearray(msg.pack(mav)))


def _heartbeat(mav_type: int, autopilot: int, custom_mode: int = 0, base_mode: int = 0) -> Any:
    return M.MAVLink_heartbeat_message(mav_type, autopilot, base_mode, custom_mode, M.MAV_STATE_STANDBY, 3)


def _bound_vehicle(system: int = 3) -> tuple[Vehicle, _Recorder]:
    vehicle = Vehicle("udpout:127.0.0.1:9", fleet_origin=ORIGIN)
    recorder = _Recorder()
    vehicle.link = recorder  # type: ignore[assignment]
    vehicle.system_id, vehicle.component_id = system, M.MAV_COMP_ID_AUTOPILOT1
    vehicle.autopilot, vehicle.mav_type = M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR
    return vehicle, recorder


def _origin_message(east_north_up_m: tuple[float, float, float]) -> Any:
    lat, lon, alt = enu_to_geodetic(np.array(east_north_up_m), ORIGIN)
    return M.MAVLink_gps_global_origin_message(int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                               int(round(float(alt) * 1000)), 0)


def test_only_an_autopilot_heartbeat_binds():
    vehicle = Vehicle("udpout:127.0.0.1:9", fleet_origin=ORIGIN)
    gcs = _received(_heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID), 255, 190)
    camera = _received(_heartbeat(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID), 3, M.MAV_COMP_ID_CAMERA)
    companion = _received(_heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_PX4), 3, 191)
    autopilot = _received(_heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4), 3)
    assert [vehicle.accepts_heartbeat(m) for m in (gcs, camera, companion, autopilot)] == [False, False, False, True]


def test_fleet_position_and_setpoints_use_the_vehicles_own_origin():
    vehicle, recorder = _bound_vehicle()
    vehicle._on_message(_received(_origin_message((100.0, -50.0, 2.0)), 3))
    vehicle._on_message(_received(M.MAVLink_local_position_ned_message(12_345, 1.0, 2.0, -3.0, 0.5, -0.25, 0.1), 3))
    np.testing.assert_allclose(vehicle.pos_m, [102.0, -49.0, 5.0], atol=0.01)
    np.testing.assert_allclose(vehicle.vel_mps, [-0.25, 0.5, -0.1])
    assert vehicle.time_s == pytest.approx(12.345)
    fleet = Fleet([vehicle])
    fleet.send_setpoints(np.array([[110.0, -40.0, 10.0]]), np.array([[1.0, 2.0, 0.5]]), np.array([[0.1, 0.0, -0.2]]))
    sent = recorder.sent[-1]
    assert sent.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (sent.target_system, sent.coordinate_frame, sent.time_boot_ms) == (3, M.MAV_FRAME_LOCAL_NED, 12_345)
    np.testing.assert_allclose([sent.x, sent.y, sent.z], [10.0, 10.0, -8.0], atol=0.01)
    np.testing.assert_allclose([sent.vx, sent.vy, sent.vz], [2.0, 1.0, -0.5])
    np.testing.assert_allclose([sent.afx, sent.afy, sent.afz], [0.0, 0.1, 0.2], atol=1e-7)
    assert sent.type_mask == SETPOINT_TYPE_MASK
    assert TypeMask(sent.type_mask) == TypeMask.YAW_IGNORE | TypeMask.YAW_RATE_IGNORE


def test_home_position_is_the_fallback_origin():
    vehicle, _ = _bound_vehicle()
    lat, lon, alt = enu_to_geodetic(np.array([20.0, 30.0, 1.0]), ORIGIN)
    # Home sits 2 m north and 1 m east of the local origin (x, y, z are its local NED position).
    home = M.MAVLink_home_position_message(int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                           int(round(float(alt) * 1000)), 2.0, 1.0, 0.0, [1, 0, 0, 0], 0, 0, 0, 0)
    vehicle._on_message(_received(home, 3))
    np.testing.assert_allclose(vehicle.origin_enu_m, [19.0, 28.0, 1.0], atol=0.01)
    vehicle._on_message(_received(_origin_message((0.0, 0.0, 0.0)), 3))
    np.testing.assert_allclose(vehicle.origin_enu_m, [0.0, 0.0, 0.0], atol=0.01)


def test_other_systems_are_ignored_and_statustext_is_kept():
    vehicle, _ = _bound_vehicle(system=3)
    vehicle._on_message(_received(_heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 5 << 16,
                                             M.MAV_MODE_FLAG_SAFETY_ARMED), 4))
    assert not vehicle.armed
    vehicle._on_message(_received(_heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 6 << 16,
                                             M.MAV_MODE_FLAG_SAFETY_ARMED), 3))
    assert vehicle.armed and vehicle.custom_mode == 6 << 16
    vehicle._on_message(_received(M.MAVLink_statustext_message(M.MAV_SEVERITY_WARNING, b"Arming denied"), 3, 191))
    assert str(vehicle.last_statustext) == "Arming denied"
    assert vehicle.status_hint() == "; vehicle says: 'Arming denied'"


def test_waits_run_on_vehicle_time():
    async def body() -> None:
        vehicle, _ = _bound_vehicle()
        vehicle._on_message(_received(M.MAVLink_attitude_message(1_000, 0, 0, 0, 0, 0, 0), 3))
        reached = vehicle.when(lambda v: v.armed, timeout_s=2.0, what="armed")
        vehicle._on_message(_received(M.MAVLink_attitude_message(2_900, 0, 0, 0, 0, 0, 0), 3))
        assert not reached.done()
        vehicle._on_message(_received(M.MAVLink_attitude_message(3_000, 0, 0, 0, 0, 0, 0), 3))
        with pytest.raises(Exception, match="armed not reached within 2 s of vehicle time"):
            await reached
        failing = vehicle.when(lambda v: False, timeout_s=math.inf, what="z_d", problem=lambda v: "disarmed")
        vehicle._on_message(_received(M.MAVLink_attitude_message(3_100, 0, 0, 0, 0, 0, 0), 3))
        with pytest.raises(Exception, match="disarmed while waiting for z_d"):
            await failing
    run(body())


def test_climb_source_ramps_then_holds():
    source: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]] = climb_source(
        np.array([1.0, 2.0, 0.0]), 10.0, 2.0, t0_s=100.0)
    pos, vel, _ = source(102.0)
    np.testing.assert_allclose(pos, [1.0, 2.0, 4.0])
    np.testing.assert_allclose(vel, [0.0, 0.0, 2.0])
    pos, vel, _ = source(200.0)
    np.testing.assert_allclose(pos, [1.0, 2.0, 10.0])
    np.testing.assert_array_equal(vel, 0.0)


def test_unsupported_autopilot_or_frame_is_refused():
    vehicle, _ = _bound_vehicle()
    vehicle.autopilot = M.MAV_AUTOPILOT_GENERIC
    with pytest.raises(UnsupportedAutopilot, match="MAV_AUTOPILOT_GENERIC is not supported"):
        adapter_for(vehicle)
    vehicle.autopilot, vehicle.mav_type = M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_FIXED_WING
    with pytest.raises(UnsupportedAutopilot, match="MAV_TYPE_FIXED_WING"):
        adapter_for(vehicle)
    with pytest.raises(ValueError, match="climb_speed_mps"):
        FlightSettings(climb_speed_mps=0.0)
    vehicle.autopilot, vehicle.mav_type = M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR
    with pytest.raises(UnsupportedAutopilot, match="below 2 Hz"):
        adapter_for(vehicle, FlightSettings(setpoint_rate_hz=2.0))
