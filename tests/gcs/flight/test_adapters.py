"""Vehicles and adapters against an in-process SITL fleet over real UDP sockets.

The fleet (``sitl_sim.fleet.SitlFleet``) runs in the test's event loop, sped up, so each
sequence (PX4 OFFBOARD climb or AUTO.TAKEOFF, ArduCopter GUIDED takeoff, landing, refusals,
retries) takes well under a second of wall time. Where a real autopilot behaves in a way our
SITL does not by itself (no GPS fix yet, a lost ACK, MAV_RESULT_IN_PROGRESS), the test
changes what one simulated vehicle sends or answers.
"""
from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Callable, Coroutine
from typing import Any

import numpy as np
import pytest

from gcs.flight.adapters import adapter_for
from gcs.flight.adapters.ardupilot import ArduCopterAdapter
from gcs.flight.adapters.base import CommandRefused, FlightSettings, StartupTimeout, UnsupportedAutopilot, climb_source
from gcs.flight.adapters.px4 import OFFBOARD_ATTEMPTS, Px4Adapter
from gcs.flight.fleet import Fleet
from gcs.flight.link_router import LinkRouter
from gcs.flight.run import FlightFailed, FormationFlight, RunConfig
from gcs.flight.setpoints import SETPOINT_FRAME, SETPOINT_TYPE_MASK
from gcs.flight.vehicle import DuplicateSystemId, NoHeartbeat, Vehicle, VehicleError, VehicleTimeout
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, TypeMask, enu_to_geodetic
from protocol.link import open_link
from protocol.modes import px4_custom_mode
from sitl_sim.fleet import FleetConfig, SitlFleet
from tests.fleet_process import free_udp_base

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
async def sitl(autopilots: tuple[str, ...], positions_m: list[list[float]], *,
               codec: str = FleetConfig.codec) -> AsyncIterator[SitlFleet]:
    """A sped-up SITL fleet in this event loop, on free loopback ports (``codec``: see FleetConfig)."""
    config = FleetConfig(initial_positions_m=np.array(positions_m, float), origin=ORIGIN, autopilots=autopilots,
                         base_port=free_udp_base(len(autopilots)), speedup=SPEEDUP, codec=codec)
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
                assert [a.firmware_version for a in adapters] == [(1, 15, 0) if family == "px4" else (4, 7, 0)] * 2
                # Each vehicle's local origin is its own home, yet both land in one fleet frame.
                pos, _ = fleet.state()
                np.testing.assert_allclose(pos, [[0.0, 0.0, 0.0], [30.0, -20.0, 0.0]], atol=0.05)
                await asyncio.gather(*(a.take_off(Z_D_M) for a in adapters))
                for a, v in zip(adapters, fleet):
                    assert a.mode == external_mode and v.armed
                    assert abs(v.pos_m[2] - Z_D_M) <= a.settings.altitude_tolerance_m
                await asyncio.gather(*(a.land() for a in adapters))
                assert not any(v.armed for v in fleet)
                assert all(a.mode == (a.external_mode if a.family == "PX4" else a.land_mode) for a in adapters)  # PX4 returns to the mode chosen before
    run(body())


def test_px4_refusal_names_the_result_and_the_vehicles_reason():
    async def body() -> None:
        async with sitl(("px4",), [[0.0, 0.0, 0.0]]) as sim:
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                await adapter.arm()  # disarmed, PX4 takes OFFBOARD without setpoints; armed it cannot run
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
            sim.endpoints[0].streams.set_interval = lambda msg_id, interval_us: M.MAV_RESULT_UNSUPPORTED  # an old ArduPilot
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                assert fleet[0].local_position is not None and fleet[0].pos_m is not None
                assert sim.autopilots[0].params["SR0_POSITION"] == 20
    run(body())


def test_bind_skips_other_components_and_detects_duplicate_system_ids():
    async def body() -> None:
        async with sitl(("px4", "px4"), [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]) as sim:
            url = urls(sim)[0]
            same = url.replace("127.0.0.1", "127.1")  # another spelling of the address: another link
            with pytest.raises(DuplicateSystemId, match=f"system id 1 answers on both {url} and {same}"):
                await Fleet.connect([url, same], fleet_origin=ORIGIN, heartbeat_timeout_s=5.0)
            # One URL for two vehicles is one link shared by them, which needs two autopilots.
            with pytest.raises(NoHeartbeat, match=f"2 vehicles share {url}, but 1 autopilots answered on it"):
                await Fleet.connect([url, url], fleet_origin=ORIGIN, heartbeat_timeout_s=1.5)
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


def test_only_an_autopilot_heartbeat_is_taken_for_a_vehicle():
    heard = []
    router = LinkRouter(url="udpin:127.0.0.1:9", network="", index=0, on_autopilot=heard.append)
    router.link = type("BoundLink", (), {"bound_sources": {(3, 1): ("127.0.0.1", 14540)}})()
    for msg in (_received(_heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID), 255, 190),
                _received(_heartbeat(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID), 3, M.MAV_COMP_ID_CAMERA),
                _received(_heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_PX4), 3, 191),
                _received(_heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4), 3)):
        router(msg)
    assert [(h.system_id, h.component_id, h.origin) for h in heard] == [(3, 1, "127.0.0.1:14540")]
    assert router.heard_non_autopilots == {(255, 190): M.MAV_TYPE_GCS, (3, M.MAV_COMP_ID_CAMERA): M.MAV_TYPE_CAMERA,
                                           (3, 191): M.MAV_TYPE_ONBOARD_CONTROLLER}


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


# ----- the families' sequences, after their documentation -----

def test_px4_auto_takeoff_then_offboard():
    async def body() -> None:
        async with sitl(("px4",), [[0.0, 0.0, 0.0]]) as sim:
            async with await connect(sim) as fleet:
                vehicle = fleet[0]
                modes: list[str] = []
                adapter = adapter_for(vehicle, FlightSettings(px4_takeoff="auto"))
                vehicle.guard = None
                await adapter.prepare()
                watch = vehicle.when(lambda v: modes.append(adapter.mode) or False, timeout_s=math.inf, what="modes")
                await adapter.take_off(Z_D_M)
                _forget_wait(watch)
                assert [m for i, m in enumerate(modes) if i == 0 or modes[i - 1] != m][-3:] == [
                    "AUTO.TAKEOFF", "AUTO.LOITER", "OFFBOARD"]
                assert abs(vehicle.pos_m[2] - Z_D_M) <= adapter.settings.altitude_tolerance_m
                assert vehicle.guard is not None  # engaged
                await adapter.land()
                assert not vehicle.armed
    run(body())


def _forget_wait(future: asyncio.Future[None]) -> None:
    future.cancel()


def test_px4_offboard_rejection_is_retried_while_streaming():
    async def body() -> None:
        async with sitl(("px4",), [[0.0, 0.0, 0.0]]) as sim:
            autopilot = sim.autopilots[0]
            refusals = []
            real = autopilot.mode_change_problem

            def slow_commander(mode: str) -> str | None:
                if mode == "OFFBOARD" and len(refusals) < OFFBOARD_ATTEMPTS - 1:
                    refusals.append(autopilot._now_s)
                    return "Offboard denied: no setpoint stream"
                return real(mode)

            autopilot.mode_change_problem = slow_commander
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                await adapter.take_off(Z_D_M)
                assert len(refusals) == OFFBOARD_ATTEMPTS - 1 and adapter.mode == "OFFBOARD"
                await adapter.land()
    run(body())


class _Rewriting:
    """Stands in for a simulated vehicle's link and lets ``rewrite`` change or drop what it sends.

    Message by message: the fleet must run with ``codec="pymavlink"``, or its batch path packs the
    high-rate telemetry itself and hands the link bytes (``send_bytes``), past the rewrite."""

    def __init__(self, sim: SitlFleet, index: int, rewrite: Callable[[Any], Any]) -> None:
        endpoint = sim.endpoints[index]
        self.link = endpoint.link
        self.rewrite = rewrite
        endpoint.link = self

    def __getattr__(self, name: str) -> Any:
        return getattr(self.link, name)

    def send(self, msg: Any) -> None:
        msg = self.rewrite(msg)
        if msg is not None:
            self.link.send(msg)


class _VehicleWithoutFix(_Rewriting):
    """Before ``fix_at_s`` (sim time) the vehicle has no 3D fix and no EKF origin, as ArduPilot
    after boot: GPS_RAW_INT says NO_FIX, neither GPS_GLOBAL_ORIGIN nor LOCAL_POSITION_NED is
    sent (ArduCopter sends no local position before its origin), and ArduPilot's pre-arm check
    text goes out instead."""

    def __init__(self, sim: SitlFleet, index: int, fix_at_s: float) -> None:
        super().__init__(sim, index, self._before_the_fix)
        self.sim = sim
        self.fix_at_s = fix_at_s

    def _before_the_fix(self, msg: Any) -> Any:
        if self.sim.now_s < self.fix_at_s:
            kind = msg.get_type()
            if kind in ("GPS_GLOBAL_ORIGIN", "LOCAL_POSITION_NED"):
                return None
            if kind == "GPS_RAW_INT":
                msg.fix_type = M.GPS_FIX_TYPE_NO_FIX
                self.link.send(M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, b"PreArm: Need 3D Fix"))
        return msg


def _version(flight_sw_version: int | None = None, capabilities: int | None = None) -> Callable[[Any], Any]:
    """A rewrite that changes AUTOPILOT_VERSION's firmware version or capabilities."""
    def rewrite(msg: Any) -> Any:
        if msg.get_type() == "AUTOPILOT_VERSION":
            if flight_sw_version is not None:
                msg.flight_sw_version = flight_sw_version
            if capabilities is not None:
                msg.capabilities = capabilities
        return msg
    return rewrite


def test_an_ardupilot_older_than_4_gets_its_data_streams_requested():
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]], codec="pymavlink") as sim:
            _Rewriting(sim, 0, _version(flight_sw_version=(3 << 24) | (6 << 16) | (12 << 8)))
            intervals = []
            handle = sim.endpoints[0].on_message
            sim.endpoints[0].on_message = lambda msg: (
                intervals.append(msg) if msg.get_type() == "COMMAND_LONG"
                and msg.command == M.MAV_CMD_SET_MESSAGE_INTERVAL else None) or handle(msg)
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                assert adapter.firmware_version == (3, 6, 12)
                assert intervals == [] and sim.autopilots[0].params["SR0_POSITION"] == 20
    run(body())


def test_a_vehicle_that_takes_no_local_setpoints_is_refused():
    async def body() -> None:
        async with sitl(("px4",), [[0.0, 0.0, 0.0]], codec="pymavlink") as sim:
            _Rewriting(sim, 0, _version(capabilities=M.MAV_PROTOCOL_CAPABILITY_MAVLINK2))
            async with await connect(sim) as fleet:
                with pytest.raises(UnsupportedAutopilot, match="takes no SET_POSITION_TARGET_LOCAL_NED"):
                    await adapter_for(fleet[0]).prepare()
    run(body())


def test_ardupilot_waits_for_the_ekf_origin_and_a_3d_fix_before_arming(caplog):
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]], codec="pymavlink") as sim:
            no_fix = _VehicleWithoutFix(sim, 0, fix_at_s=sim.now_s + 8.0)
            armed_at = []
            real_arm = sim.autopilots[0].arm
            sim.autopilots[0].arm = lambda arm, *, force: armed_at.append(sim.now_s) or real_arm(arm, force=force)
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                assert fleet[0].gps_fix_type >= M.GPS_FIX_TYPE_3D_FIX and fleet[0].gps_origin is not None
                await adapter.take_off(Z_D_M)
                assert armed_at and armed_at[0] >= no_fix.fix_at_s
                await adapter.land()
    with caplog.at_level("WARNING", logger="gcs.flight.adapters"):
        run(body())
    assert any("PreArm: Need 3D Fix" in record.getMessage() for record in caplog.records)


def test_ardupilot_without_a_fix_names_its_pre_arm_checks():
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]], codec="pymavlink") as sim:
            _VehicleWithoutFix(sim, 0, fix_at_s=math.inf)
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                adapter.startup_deadline_s = asyncio.get_running_loop().time() + 3.0
                with pytest.raises(StartupTimeout, match=r"\(system 1\): no GPS 3D fix within the start-up limit; "
                                                         r"vehicle says: 'PreArm: Need 3D Fix'; "
                                                         r"pre-arm checks: PreArm: Need 3D Fix$"):
                    await adapter.prepare()
    run(body())


def test_a_run_whose_vehicle_never_gets_an_origin_fails_at_the_start_up_limit_naming_it():
    async def body() -> None:
        async with sitl(("ardupilot",) * 3, [[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 20.0, 0.0]], codec="pymavlink") as sim:
            _VehicleWithoutFix(sim, 2, fix_at_s=math.inf)
            flight = FormationFlight(load_scenario("paper-three-continuous"),
                                     RunConfig(urls=tuple(urls(sim)), duration_s=1.0, heartbeat_timeout_s=4.0))
            with pytest.raises(FlightFailed, match=r"^not ready to fly within the start-up limit of 4 s "
                                                   r"\(--heartbeat-timeout\): \S+ \(system 3\): no GPS 3D fix; "
                                                   r"vehicle says: 'PreArm: Need 3D Fix'$"):
                await flight.fly()
            assert not any(a.armed for a in sim.autopilots)
    run(body())


def test_arming_refused_while_the_estimate_settles_is_retried_until_accepted(caplog):
    """ArduCopter refuses to arm for some 20 s after its EKF origin ("Need Position Estimate"): a
    run's adapter retries until the start-up limit, a lone adapter's refusal is final."""
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]]) as sim:
            autopilot = sim.autopilots[0]
            armable_at_s = [math.inf]
            real_arm = autopilot.arm

            def arm(arm: bool, *, force: bool) -> int:
                if arm and sim.now_s < armable_at_s[0]:
                    autopilot.say(M.MAV_SEVERITY_CRITICAL, "Arm: Need Position Estimate")
                    return M.MAV_RESULT_FAILED
                return real_arm(arm, force=force)

            autopilot.arm = arm
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                await adapter.set_mode("GUIDED")
                with pytest.raises(CommandRefused, match="'Arm: Need Position Estimate'$"):
                    await adapter.arm()
                adapter.startup_deadline_s = asyncio.get_running_loop().time() + 2.0
                with pytest.raises(StartupTimeout, match=r"arming refused: MAV_RESULT_FAILED; vehicle says: "
                                                         r"'Arm: Need Position Estimate' \(retried until the "
                                                         r"start-up limit\)$"):
                    await adapter.arm()
                armable_at_s[0] = sim.now_s + 4.0
                adapter.startup_deadline_s = asyncio.get_running_loop().time() + 30.0
                await adapter.arm()
                assert fleet[0].armed and sim.now_s >= armable_at_s[0]
    with caplog.at_level("INFO", logger="gcs.flight.adapters"):
        run(body())
    assert any("retrying every 1 s" in record.getMessage() for record in caplog.records)


def test_ardupilot_refusal_shows_what_the_vehicle_said():
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]]) as sim:
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                await adapter.set_mode("LAND")
                with pytest.raises(CommandRefused, match=r"arming refused: MAV_RESULT_FAILED; "
                                                         r"vehicle says: 'Arm: Mode not armable'$"):
                    await adapter.arm()
    run(body())


def test_commands_are_resent_with_confirmation_and_in_progress_is_waited_through():
    async def body() -> None:
        async with sitl(("ardupilot",), [[0.0, 0.0, 0.0]]) as sim:
            endpoint = sim.endpoints[0]
            handle = endpoint.on_message
            arms: list[int] = []
            takeoffs: list[int] = []
            loop = asyncio.get_running_loop()

            def lossy_and_slow(msg: Any) -> None:
                if msg.get_type() == "COMMAND_LONG" and msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
                    arms.append(msg.confirmation)
                    if len(arms) == 1:
                        return  # the first one is lost
                if msg.get_type() == "COMMAND_LONG" and msg.command == M.MAV_CMD_NAV_TAKEOFF:
                    takeoffs.append(msg.confirmation)
                    # In progress now, done after longer than the per-attempt ACK timeout (1 s).
                    endpoint.link.send(M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_IN_PROGRESS, 10, 0,
                                                                     msg.get_srcSystem(), msg.get_srcComponent()))
                    loop.call_later(1.5, handle, msg)
                    return
                handle(msg)

            endpoint.on_message = lossy_and_slow
            sim.autopilots[0].params.set("DISARM_DELAY", 60)  # the 1.5 s wall above are 30 s of sim time
            async with await connect(sim) as fleet:
                adapter = adapter_for(fleet[0])
                await adapter.prepare()
                await adapter.take_off(Z_D_M)
                assert arms == [0, 1]
                assert takeoffs == [0]  # never resent while in progress
    run(body())


def test_the_gcs_system_id_is_configurable_and_may_not_be_a_vehicles():
    async def body() -> None:
        async with sitl(("px4",), [[0.0, 0.0, 0.0]]) as sim:
            heard: list[int] = []
            sim.endpoints[0].on_message = (lambda msg, handle=sim.endpoints[0].on_message:
                                           heard.append(msg.get_srcSystem()) or handle(msg))
            async with await connect(sim, gcs_system_id=200) as fleet:
                await fleet[0].link.wait_for(lambda m: m.get_type() == "HEARTBEAT", 2.0)
            assert set(heard) == {200}
            with pytest.raises(DuplicateSystemId, match=r"has system id 1, the ground station's own.*--gcs-sysid"):
                await connect(sim, gcs_system_id=1)
    run(body())


def test_a_link_with_only_a_gcs_heartbeat_has_no_autopilot():
    async def body() -> None:
        port = free_udp_base(1)
        other_gcs = await open_link(f"udpin:127.0.0.1:{port}", source_system=7, source_component=190)
        beat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
        answering = other_gcs.subscribe(lambda m: m.get_type() == "HEARTBEAT")

        async def answer() -> None:
            while True:
                await answering.get(timeout_s=10.0)
                other_gcs.send(beat)

        task = asyncio.get_running_loop().create_task(answer())
        url = f"udpout:127.0.0.1:{port}"
        try:
            with pytest.raises(NoHeartbeat, match=f"^no autopilot on {url}: only heard MAV_TYPE_GCS "
                                                  r"\(system 7, component 190\) within 1.5 s$"):
                await Fleet.connect([url], fleet_origin=ORIGIN, heartbeat_timeout_s=1.5)
        finally:
            task.cancel()
            await other_gcs.aclose()
    run(body())


def test_an_ardupilot_vehicle_is_placed_from_its_ekf_origin_never_from_home():
    vehicle, _ = _bound_vehicle()
    vehicle.autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    adapter_for(vehicle)
    lat, lon, alt = enu_to_geodetic(np.array([20.0, 30.0, 1.0]), ORIGIN)
    home = M.MAVLink_home_position_message(int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                           int(round(float(alt) * 1000)), 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0, 0)
    vehicle._on_message(_received(home, 3))
    assert vehicle.origin_enu_m is None  # ArduPilot's local frame is the EKF origin's, not home's
    vehicle._on_message(_received(_origin_message((-5.0, 7.0, 0.5)), 3))
    vehicle._on_message(_received(M.MAVLink_local_position_ned_message(1000, 2.0, 1.0, -3.0, 0, 0, 0), 3))
    np.testing.assert_allclose(vehicle.pos_m, [-4.0, 9.0, 3.5], atol=0.01)


def test_a_vehicle_that_leaves_external_control_is_released():
    vehicle, recorder = _bound_vehicle()
    adapter = adapter_for(vehicle)
    offboard = px4_custom_mode("OFFBOARD")
    armed = M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    vehicle._on_message(_received(_heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, offboard, armed), 3))
    vehicle._on_message(_received(_origin_message((0.0, 0.0, 0.0)), 3))
    adapter.engage()
    fleet = Fleet([vehicle])
    setpoint = (np.array([[1.0, 2.0, 10.0]]), np.zeros((1, 3)), np.zeros((1, 3)))
    fleet.send_setpoints(*setpoint)
    assert len(recorder.sent) == 1 and vehicle.released is None
    vehicle._on_message(_received(_heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                             px4_custom_mode("POSCTL"), armed), 3))
    assert vehicle.released == "left OFFBOARD (now POSCTL)"
    fleet.send_setpoints(*setpoint)
    assert len(recorder.sent) == 1  # nothing more
    run(adapter.land())  # a released vehicle is the pilot's: no landing command
    assert len(recorder.sent) == 1


def test_each_family_takes_the_setpoint_frame_the_gcs_sends():
    assert Px4Adapter.local_frames == {M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED}  # PX4 "Offboard Mode"
    assert SETPOINT_FRAME in Px4Adapter.local_frames and SETPOINT_FRAME in ArduCopterAdapter.local_frames


def test_the_leader_is_found_by_system_id():
    vehicles = [_bound_vehicle(system)[0] for system in (4, 9, 2)]
    fleet = Fleet(vehicles)
    assert fleet.index_of(9) == 1
    with pytest.raises(VehicleError, match="no vehicle has system id 5; the fleet has 4, 9, 2"):
        fleet.index_of(5)
