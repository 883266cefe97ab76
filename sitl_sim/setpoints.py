"""SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT decoded into fleet-frame targets.

MAVLink local frames are NED relative to the vehicle's home (its local origin, as for a
freshly booted autopilot), body frames are turned by the vehicle's heading only, and
global positions are WGS-84; a :class:`sitl_sim.autopilot.Target` is the paper's ENU in the
fleet frame. Every conversion goes through :mod:`protocol.frames`. Which frames a vehicle
takes is its family's fact; the endpoint checks that before decoding.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from protocol.dialect import mavlink as M
from protocol.frames import (GeoPoint, UsedFields, body_ned_to_local_ned, deg_from_e7, euler_enu_to_ned,
                             geodetic_to_enu, ned_to_enu, ned_to_enu_xyz, yaw_ned_to_enu_float, yaw_rate_ned_to_enu)
from sitl_sim.autopilot import Target
from sitl_sim.telemetry import PhysicalState

_BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)


class BadCoordinates(ValueError):
    """A global setpoint's latitude, longitude or altitude is off the globe or not a number."""


def local_target(msg: M.MAVLink_message, use: UsedFields, home_enu_m: np.ndarray,
                 read_state: Callable[[], PhysicalState]) -> Target:
    """The target of a SET_POSITION_TARGET_LOCAL_NED in a local or body frame (``use``: its type_mask's groups)."""
    frame = msg.coordinate_frame
    if frame in _BODY_FRAMES:
        state = read_state()
        ned = np.array((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz), float).reshape(3, 3)
        with np.errstate(invalid="ignore", over="ignore"):  # NaN or huge setpoints are refused by the autopilot
            ned = body_ned_to_local_ned(ned, float(euler_enu_to_ned(state.euler_rad)[2]))
        pos, vel, acc = ned_to_enu(ned)
        base = state.pos_m
    else:
        # Local NED, swapped to ENU as Python floats: a numpy frame conversion of the (3, 3)
        # block costs more than the rest of the setpoint (thousands a second in a big fleet).
        pos = np.array(ned_to_enu_xyz(msg.x, msg.y, msg.z)) if use.position else None
        vel = np.array(ned_to_enu_xyz(msg.vx, msg.vy, msg.vz)) if use.velocity else None
        acc = np.array(ned_to_enu_xyz(msg.afx, msg.afy, msg.afz)) if use.acceleration else None
        base = read_state().pos_m if frame == M.MAV_FRAME_LOCAL_OFFSET_NED else home_enu_m
    return Target(
        pos_m=base + pos if use.position else None,
        vel_mps=vel if use.velocity else None,
        acc_mps2=acc if use.acceleration else None,
        yaw_rad=yaw_ned_to_enu_float(msg.yaw) if use.yaw else None,
        yaw_rate_radps=yaw_rate_ned_to_enu(msg.yaw_rate) if use.yaw_rate else None)


def global_target(msg: M.MAVLink_message, use: UsedFields, *, home_alt_m: float, fleet_origin: GeoPoint) -> Target:
    """The target of a SET_POSITION_TARGET_GLOBAL_INT (altitude AMSL, or above home in the
    relative and terrain frames); raises :class:`BadCoordinates`."""
    pos = None
    if use.position:
        alt = msg.alt if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_INT else msg.alt + home_alt_m
        lat, lon = deg_from_e7(msg.lat_int), deg_from_e7(msg.lon_int)
        if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
            raise BadCoordinates(f"latitude {lat}, longitude {lon}, altitude {alt}")
        pos = geodetic_to_enu(lat, lon, alt, fleet_origin).reshape(3)
    return Target(
        pos_m=pos,
        vel_mps=np.array(ned_to_enu_xyz(msg.vx, msg.vy, msg.vz), float) if use.velocity else None,
        acc_mps2=np.array(ned_to_enu_xyz(msg.afx, msg.afy, msg.afz), float) if use.acceleration else None,
        yaw_rad=yaw_ned_to_enu_float(msg.yaw) if use.yaw else None,
        yaw_rate_radps=yaw_rate_ned_to_enu(msg.yaw_rate) if use.yaw_rate else None)
