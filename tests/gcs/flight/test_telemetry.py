"""gcs.flight.telemetry on its own, without a link: the state decoded from crafted messages."""
from __future__ import annotations

import numpy as np

from gcs.flight.telemetry import DECODERS, VehicleTelemetry
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic

ORIGIN = GeoPoint(53.567, 10.106, 10.0)


def _decode(telemetry: VehicleTelemetry, msg: M.MAVLink_message) -> None:
    DECODERS[msg.get_type()](telemetry, msg)


def test_positions_are_placed_in_the_fleet_frame_from_the_ekf_origin():
    telemetry = VehicleTelemetry("udpout:127.0.0.1:9", fleet_origin=ORIGIN)
    lat, lon, alt = enu_to_geodetic(np.array([30.0, -20.0, 0.0]), ORIGIN)
    _decode(telemetry, M.MAVLink_gps_global_origin_message(int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                                           int(round(float(alt) * 1000)), 0))
    _decode(telemetry, M.MAVLink_local_position_ned_message(4_250, 1.0, 2.0, -10.0, 0.5, 0.0, 0.0))
    assert np.allclose(telemetry.pos_m, [32.0, -19.0, 10.0], atol=0.01)
    assert np.allclose(telemetry.vel_mps, [0.0, 0.5, 0.0])
    assert telemetry.time_s == 4.25 and telemetry.position_updates == 1


def test_a_heartbeat_is_dated_by_the_newest_vehicle_time():
    telemetry = VehicleTelemetry("udpout:127.0.0.1:9", fleet_origin=ORIGIN)
    _decode(telemetry, M.MAVLink_attitude_message(7_000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    _decode(telemetry, M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                   M.MAV_MODE_FLAG_SAFETY_ARMED, 6 << 16, M.MAV_STATE_ACTIVE, 3))
    assert telemetry.heartbeat_time_s == 7.0 and telemetry.armed and telemetry.tilt_rad == 0.0
