"""Hostile input to the ground station (issue #7, item 5): garbage, broken frames, impossible telemetry.

A :class:`~gcs.flight.fleet.Fleet` binds to a fake autopilot (a loopback link sending HEARTBEATs
and telemetry as system 7), which then fires :class:`tests.fuzz_packets.PacketFuzzer` packets
at the GCS link from its own address: garbage, broken frames, telemetry from other systems
and components, and telemetry from the autopilot itself with NaN, infinite or off-the-globe
fields. Between batches it sends valid telemetry. Afterwards the vehicle's state must be what
the valid telemetry said, every impossible message counted in ``rejected_messages``, and the
link's counters must account for every datagram. ``FUZZ_SEED=N`` tries another seed.

The properties below check the rejection rule on its own, without sockets.
"""
from __future__ import annotations

import asyncio
import math
import os
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.flight.fleet import Fleet
from gcs.flight.plausibility import MAX_LOCAL_HORIZONTAL_M, MAX_LOCAL_VERTICAL_M, MAX_SPEED_MPS
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, geodetic_to_enu, ned_to_enu
from protocol.link import open_link
from protocol.modes import px4_custom_mode
from tests.fuzz_packets import FuzzTotals, PacketFuzzer

SEED = int(os.environ.get("FUZZ_SEED", "20260107"))
ORIGIN = GeoPoint(lat_deg=53.567, lon_deg=10.106, alt_m=10.0)
SYSID, COMPID = 7, M.MAV_COMP_ID_AUTOPILOT1
BATCH = 50
TIMEOUT_S = 10.0
HOME_E7 = (int(53.5671 * 1e7), int(10.1062 * 1e7))
ORIGIN_E7 = (int(53.5670 * 1e7), int(10.1061 * 1e7))


def _heartbeat() -> M.MAVLink_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                       px4_custom_mode("POSCTL"), M.MAV_STATE_STANDBY, 3)


def _position(k: int) -> M.MAVLink_message:
    """The k-th valid LOCAL_POSITION_NED: 100 ms apart, a position that says k."""
    return M.MAVLink_local_position_ned_message(1000 + 100 * k, 0.5 * k, -0.25 * k, -1.0, 0.1, 0.2, -0.3)


def _telemetry() -> list[M.MAVLink_message]:
    return [
        M.MAVLink_gps_global_origin_message(*ORIGIN_E7, 12_000, 0),
        M.MAVLink_home_position_message(*HOME_E7, 12_500, 1.0, 2.0, -0.5, [1, 0, 0, 0], 0, 0, 0, 0),
        M.MAVLink_attitude_message(900, 0.1, -0.05, 1.0, 0, 0, 0),
        M.MAVLink_global_position_int_message(950, *HOME_E7, 13_000, 500, 0, 0, 0, 9000),
        M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_ON_GROUND),
        M.MAVLink_sys_status_message(0, 0, 0, 0, 16_000, 0, 87, 0, 0, 0, 0, 0, 0),
        M.MAVLink_gps_raw_int_message(0, M.GPS_FIX_TYPE_3D_FIX, *HOME_E7, 13_000, 80, 120, 0, 0, 12),
        _position(0),
    ]


def _f32(*values: float) -> list[float]:
    """What the values read as after a trip in MAVLink's float fields."""
    return [float(np.float32(v)) for v in values]


def _expected(k: int) -> dict:
    """The vehicle's state after the valid telemetry up to position k."""
    ned = _position(k)
    pos_ned, vel_ned = _f32(ned.x, ned.y, ned.z), _f32(ned.vx, ned.vy, ned.vz)
    roll, pitch = _f32(0.1, -0.05)
    origin = geodetic_to_enu(ORIGIN_E7[0] * 1e-7, ORIGIN_E7[1] * 1e-7, 12.0, ORIGIN).reshape(3)
    return {
        "ids": (SYSID, COMPID), "modes": (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_custom_mode("POSCTL")),
        "armed": False, "landed": M.MAV_LANDED_STATE_ON_GROUND, "time_s": ned.time_boot_ms * 1e-3,
        "pos_ned": pos_ned, "vel_ned": vel_ned, "pos_m": (origin + ned_to_enu(np.array(pos_ned))).tolist(),
        "tilt": math.acos(math.cos(roll) * math.cos(pitch)), "global": (HOME_E7[0] * 1e-7, HOME_E7[1] * 1e-7, 13.0),
        "battery": 87, "fix": M.GPS_FIX_TYPE_3D_FIX, "statustexts": 0, "released": None,
    }


def _state(vehicle: Vehicle) -> dict:
    lp, gp = vehicle.local_position, vehicle.global_position
    return {
        "ids": (vehicle.system_id, vehicle.component_id), "modes": (vehicle.base_mode, vehicle.custom_mode),
        "armed": vehicle.armed, "landed": vehicle.landed_state, "time_s": vehicle.time_s,
        "pos_ned": lp.pos_ned_m.tolist(), "vel_ned": lp.vel_ned_mps.tolist(), "pos_m": vehicle.pos_m.tolist(),
        "tilt": vehicle.tilt_rad, "global": (gp.lat_deg, gp.lon_deg, gp.alt_m),
        "battery": vehicle.battery_remaining_pct, "fix": vehicle.gps_fix_type,
        "statustexts": vehicle.statustext_count, "released": vehicle.released,
    }


async def _until(condition, what: str) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not condition():
        assert time.monotonic() < deadline, what
        await asyncio.sleep(0.001 if time.monotonic() + 1 < deadline else 0.01)


async def _fuzz_gcs(count: int, seed: int) -> None:
    loop = asyncio.get_running_loop()
    loop_errors: list[dict] = []
    loop.set_exception_handler(lambda _loop, context: loop_errors.append(context))
    autopilot = await open_link("udpin:127.0.0.1:0", source_system=SYSID, source_component=COMPID)

    async def announce() -> None:
        while True:
            if autopilot.peers:
                autopilot.send(_heartbeat())
            await asyncio.sleep(0.05)

    announcer = loop.create_task(announce())
    try:
        async with await Fleet.connect([f"udpout:127.0.0.1:{autopilot.local_address[1]}"], fleet_origin=ORIGIN,
                                       heartbeat_timeout_s=5.0) as fleet:
            announcer.cancel()
            vehicle = fleet[0]
            stats = vehicle.link.stats
            for msg in _telemetry():
                autopilot.send(msg)
            await _until(lambda: vehicle.position_updates == 1 and vehicle.tilt_rad is not None, "no telemetry")
            assert _state(vehicle) == _expected(0)
            rx_packets, rx_bytes, parse_errors = stats.rx_packets, stats.rx_bytes, stats.parse_errors
            fuzzer = PacketFuzzer(seed, audience="gcs", system_id=SYSID, component_id=COMPID)
            totals = FuzzTotals()
            k = 0
            for done in range(0, count, BATCH):
                for packet in fuzzer.packets(min(BATCH, count - done)):
                    autopilot.send_bytes(packet.data)
                    totals.add(packet)
                k += 1
                autopilot.send(_position(k))
                autopilot.send(_heartbeat())
                frames = _position(k).pack(autopilot.mav), _heartbeat().pack(autopilot.mav)
                expected_bytes = rx_bytes + totals.bytes + k * sum(map(len, frames))
                await _until(lambda: stats.rx_bytes >= expected_bytes, f"seed {seed}: the GCS stopped reading")
            why = f"seed {seed}: {fuzzer.kinds}"
            assert not loop_errors, why
            assert stats.callback_errors == 0, why
            assert stats.rx_packets - rx_packets == totals.delivered + 2 * k, why
            assert stats.parse_errors - parse_errors >= totals.garbage_datagrams, why
            assert vehicle.rejected_messages == sum(totals.to_receiver.values()) > 0, why
            assert _state(vehicle) == _expected(k), why
            pos, vel = fleet.state()
            assert np.isfinite(pos).all() and np.isfinite(vel).all(), why
            print(f"GCS, seed {seed}: {totals.datagrams} datagrams ({totals.garbage_datagrams} garbage, "
                  f"{totals.delivered} messages); parse errors {stats.parse_errors - parse_errors}, "
                  f"{vehicle.rejected_messages} rejected")
    finally:
        announcer.cancel()
        await autopilot.aclose()


def test_fuzzed_packets_to_the_gcs():
    asyncio.run(_fuzz_gcs(10_000, SEED))


@pytest.mark.slow
def test_100k_fuzzed_packets_to_the_gcs():
    asyncio.run(_fuzz_gcs(100_000, SEED))


# ----- the rule on its own, without sockets -----
class _Link:
    def send(self, msg) -> None:
        pass


def _bound_vehicle() -> Vehicle:
    vehicle = Vehicle("udpout:127.0.0.1:14540", fleet_origin=ORIGIN)
    vehicle.link = _Link()
    vehicle.system_id, vehicle.component_id = SYSID, COMPID
    return vehicle


def _from_autopilot(msg: M.MAVLink_message) -> M.MAVLink_message:
    msg.pack(M.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID))  # gives it the autopilot's header
    return msg


floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


def _within_bounds(values: list[float]) -> bool:
    north, east, down, *vel = values
    return (all(map(math.isfinite, values)) and max(abs(north), abs(east)) <= MAX_LOCAL_HORIZONTAL_M
            and abs(down) <= MAX_LOCAL_VERTICAL_M and math.hypot(*vel) <= MAX_SPEED_MPS)


@settings(max_examples=300, deadline=None)
@given(st.lists(floats, min_size=6, max_size=6), st.integers(0, 2**32 - 1))
def test_local_position_is_taken_only_when_finite_and_within_bounds(values, time_boot_ms):
    vehicle = _bound_vehicle()
    vehicle.receive(_from_autopilot(M.MAVLink_local_position_ned_message(time_boot_ms, *values)))
    if _within_bounds(values):
        assert vehicle.local_position.pos_ned_m.tolist() == values[:3] and vehicle.rejected_messages == 0
        assert vehicle.time_s == time_boot_ms * 1e-3
    else:
        assert vehicle.local_position is None and vehicle.time_s is None and vehicle.rejected_messages == 1


@settings(max_examples=300, deadline=None)
@given(floats, floats)
def test_attitude_is_taken_only_when_finite_and_an_angle(roll, pitch):
    vehicle = _bound_vehicle()
    vehicle.receive(_from_autopilot(M.MAVLink_attitude_message(5, roll, pitch, 0, 0, 0, 0)))
    if math.isfinite(roll) and math.isfinite(pitch) and max(abs(roll), abs(pitch)) <= math.pi:
        assert 0 <= vehicle.tilt_rad <= math.pi and vehicle.rejected_messages == 0
    else:
        assert vehicle.tilt_rad is None and vehicle.rejected_messages == 1


@settings(max_examples=300, deadline=None)
@given(st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1), st.lists(floats, min_size=3, max_size=3))
def test_origin_and_home_are_taken_only_on_the_globe(lat_e7, lon_e7, xyz):
    vehicle = _bound_vehicle()
    vehicle.origin_from_home = True
    vehicle.receive(_from_autopilot(M.MAVLink_home_position_message(lat_e7, lon_e7, 0, *xyz, [1, 0, 0, 0],
                                                                    0, 0, 0, 0)))
    on_globe = abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000
    if on_globe and all(map(math.isfinite, xyz)):
        assert np.isfinite(vehicle.origin_enu_m).all() and vehicle.rejected_messages == 0
    else:
        assert vehicle.home is None and vehicle.origin_enu_m is None and vehicle.rejected_messages == 1
    vehicle.receive(_from_autopilot(M.MAVLink_gps_global_origin_message(lat_e7, lon_e7, 0, 0)))
    assert (vehicle.gps_origin is not None) == on_globe
