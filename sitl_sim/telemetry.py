"""Telemetry: the fleet's state converted for MAVLink once per tick, and each vehicle's message builders.

:class:`FleetTelemetry` converts the whole fleet's physical state (fleet frame ENU, SI
units) for MAVLink in a few vectorised calls, through :mod:`protocol.frames`; a
:class:`PhysicalState` is one vehicle's row of it. :class:`VehicleTelemetry` builds one
vehicle's messages, each a function of (sim time, that row): MAVLink local frames are NED
relative to the vehicle's home (= its local origin, as for a freshly booted autopilot).
A builder returns None for a message the vehicle cannot send yet (:mod:`sitl_sim.boot`: no
LOCAL_POSITION_NED, GPS_GLOBAL_ORIGIN or HOME_POSITION before the EKF origin, GPS_RAW_INT
without a fix until it has one).
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from functools import cached_property

import numpy as np

from protocol.dialect import mavlink as M
from protocol.frames import (GeoPoint, body_rates_enu_to_ned, course_ned_rad, deg_e7, deg_e7_array,
                             enu_to_geodetic, enu_to_ned, euler_enu_to_ned, heading_cdeg, ned_gather,
                             yaw_enu_to_ned_float, yaw_rate_enu_to_ned)
from sitl_sim.autopilot import Autopilot, ReferenceRow
from sitl_sim.battery import CELLS, Battery

INT16_MAX = 32767
UINT16_MAX = 65535
UNIX_EPOCH_OFFSET_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z: SYSTEM_TIME is sim time from there
STREAMED = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_ATTITUDE,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
            M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
            M.MAVLINK_MSG_ID_VFR_HUD)
"""The messages a vehicle can stream (AUTOPILOT_VERSION is only sent on request)."""
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY)
# The model state's (e, n, u) and (ve, vn, vu), at columns 0 and 6, as LOCAL_POSITION_NED's (n, e, d, vn, ve, vd):
# the gather of protocol.frames.enu_columns_to_ned, made once (this runs before every tick's reports).
_LOCAL_NED_COLUMNS, _LOCAL_NED_SIGNS = ned_gather((0, 6))

MessageBuilder = Callable[[float, "PhysicalState"], "M.MAVLink_message | None"]
"""(sim time in s, the vehicle's row of the tick's telemetry) -> message, or None if it has none yet."""


@functools.lru_cache(maxsize=16)
def _home_ned_offset(home_enu_bytes: bytes) -> np.ndarray:
    """(N, 6) from the bytes of the (N, 3) homes (fleet frame ENU): each home in NED and zero velocity,
    what :attr:`FleetTelemetry.local_ned` subtracts (the homes never move, so this is made once)."""
    home = np.frombuffer(home_enu_bytes).reshape(-1, 3)
    offset = np.hstack((enu_to_ned(home), np.zeros_like(home)))
    offset.setflags(write=False)
    return offset


class FleetTelemetry:
    """The whole fleet's physical state at one tick, converted for MAVLink once for all vehicles.

    The fleet builds one after every physics advance from a snapshot of its arrays (fleet
    frame ENU) that nobody writes to afterwards. Each conversion (NED, attitude, WGS-84, ...)
    runs vectorised over the fleet the first time a message of the tick needs it and is kept
    as lists of Python numbers, what the message constructors take: per-vehicle numpy calls
    cost more than the packing itself.

    Args:
        state: (N, 12) model states, see :mod:`sitl_sim.model` for the layout.
        thrust_n: (N,) total rotor thrust, N.
        home_enu_m: (N, 3) every vehicle's home (its local NED origin) in the fleet frame.
        origin: geodetic origin of the fleet frame.
    """

    def __init__(self, *, state: np.ndarray, thrust_n: np.ndarray, home_enu_m: np.ndarray,
                 origin: GeoPoint) -> None:
        self.state = state
        self.thrust_n: list[float] = thrust_n.tolist()
        self.on_ground: list[bool] = (state[:, 2] <= 0.0).tolist()
        self.home_enu_m = home_enu_m
        self.origin = origin

    def row(self, index: int) -> PhysicalState:
        return PhysicalState(self, index)

    @cached_property
    def local_ned_array(self) -> np.ndarray:
        """(N, 6) per vehicle (n, e, d, vn, ve, vd): LOCAL_POSITION_NED relative to its home, m and m/s."""
        # One gather and one multiply-add: this runs before every tick's position reports, on their path.
        offset = _home_ned_offset(np.ascontiguousarray(self.home_enu_m, dtype=float).tobytes())
        return self.state[:, _LOCAL_NED_COLUMNS] * _LOCAL_NED_SIGNS - offset

    @cached_property
    def local_ned(self) -> list[list[float]]:
        """:attr:`local_ned_array` as Python numbers, what the message constructors take."""
        return self.local_ned_array.tolist()

    @cached_property
    def _euler_ned_rad(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return euler_enu_to_ned(self.state[:, 3:6])

    @cached_property
    def attitude_array(self) -> np.ndarray:
        """(N, 6) per vehicle (roll, pitch, yaw, rollspeed, pitchspeed, yawspeed) in NED, rad and rad/s, see
        :func:`protocol.frames.euler_enu_to_ned`."""
        return np.column_stack((*self._euler_ned_rad, *body_rates_enu_to_ned(self.state[:, 9:12])))

    @cached_property
    def attitude(self) -> list[list[float]]:
        """:attr:`attitude_array` as Python numbers."""
        return self.attitude_array.tolist()

    @cached_property
    def heading_cdeg(self) -> list[int]:
        """Per vehicle heading from north, clockwise, centidegrees in [0, 36000)."""
        return heading_cdeg(self._euler_ned_rad[2]).tolist()

    @cached_property
    def geodetic(self) -> tuple[list[int], list[int], list[float]]:
        """Per vehicle latitude and longitude (degE7) and altitude AMSL (m)."""
        lat, lon, alt = enu_to_geodetic(self.state[:, 0:3], self.origin)
        return deg_e7_array(lat).tolist(), deg_e7_array(lon).tolist(), alt.tolist()

    @cached_property
    def ground(self) -> tuple[list[float], list[int]]:
        """Per vehicle horizontal speed (m/s) and course over ground (cdeg from north, clockwise)."""
        vel = self.state[:, 6:9]
        return np.hypot(vel[:, 0], vel[:, 1]).tolist(), heading_cdeg(course_ned_rad(vel)).tolist()


class PhysicalState:
    """One vehicle's row of a :class:`FleetTelemetry` (fleet frame ENU, SI units); arrays are copies."""

    __slots__ = ("fleet", "index")

    def __init__(self, fleet: FleetTelemetry, index: int) -> None:
        self.fleet = fleet
        self.index = index

    @property
    def pos_m(self) -> np.ndarray:
        return self.fleet.state[self.index, 0:3].copy()

    @property
    def vel_mps(self) -> np.ndarray:
        return self.fleet.state[self.index, 6:9].copy()

    @property
    def euler_rad(self) -> np.ndarray:
        """Paper convention: φ about x (east), θ about y (north), ψ from x, CCW."""
        return self.fleet.state[self.index, 3:6].copy()

    @property
    def rates_radps(self) -> np.ndarray:
        return self.fleet.state[self.index, 9:12].copy()

    @property
    def thrust_n(self) -> float:
        return self.fleet.thrust_n[self.index]

    @property
    def on_ground(self) -> bool:
        return self.fleet.on_ground[self.index]


def _geodetic(s: PhysicalState) -> tuple[int, int, float]:
    lat, lon, alt = s.fleet.geodetic
    return lat[s.index], lon[s.index], alt[s.index]


class VehicleTelemetry:
    """One vehicle's telemetry messages, built from its autopilot, its battery and its row of the tick.

    Args:
        autopilot: the vehicle's personality (mode, arming, landed state, family facts).
        home: the vehicle's home (its local NED origin) in WGS-84; ``home_enu_m`` the same in
            the fleet frame.
        battery: what SYS_STATUS and BATTERY_STATUS report.

    :attr:`reference` is the row the vehicle's controller tracks, which the fleet sets when
    it changes (POSITION_TARGET_LOCAL_NED reports it).
    """

    def __init__(self, *, autopilot: Autopilot, home: GeoPoint, home_enu_m: np.ndarray, battery: Battery) -> None:
        self.autopilot = autopilot
        self.sysid = autopilot.system_id
        self.home = home
        self.home_enu_m = home_enu_m
        self.battery = battery
        self.reference = ReferenceRow(pos_m=home_enu_m.copy())
        self._origin_s = autopilot.boot.timeline.ekf_origin_s  # read before every position report
        self.builders: dict[int, MessageBuilder] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat, M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position, M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status, M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target, M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }
        """Message id -> its builder."""

    def heartbeat(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        ap = self.autopilot
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, ap.facts.mav_autopilot, ap.base_mode(),
                                           ap.custom_mode(), status, 3)

    def sys_status(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        volts, remaining = self.battery.voltage_and_remaining()
        ap = self.autopilot
        prearm = M.MAV_SYS_STATUS_PREARM_CHECK
        if ap.facts.prearm_bit:  # ArduCopter: present and enabled, healthy once its checks pass
            present = SENSORS | prearm
            health = present if ap.prearm_ok(t) else SENSORS
        else:  # PX4: never present nor enabled, yet healthy
            present, health = SENSORS, SENSORS | prearm
        return M.MAVLink_sys_status_message(present, present, health, 200, int(volts * 1000),
                                            int(self.battery.current_a(s.thrust_n, self.autopilot.armed) * 100),
                                            remaining, 0, 0, 0, 0, 0, 0)

    def attitude(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        return M.MAVLink_attitude_message(round(t * 1000), *s.fleet.attitude[s.index])

    def has_local_position(self, t: float) -> bool:
        """Whether the vehicle has a local position to report at sim time ``t`` (not before its EKF origin)."""
        return t >= self._origin_s

    def local_position(self, t: float, s: PhysicalState) -> M.MAVLink_message | None:
        if t < self._origin_s:
            return None
        return M.MAVLink_local_position_ned_message(round(t * 1000), *s.fleet.local_ned[s.index])

    def global_position(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        lat, lon, alt = _geodetic(s)
        _, _, _, vn, ve, vd = s.fleet.local_ned[s.index]
        return M.MAVLink_global_position_int_message(
            round(t * 1000), lat, lon, int(alt * 1000), int((alt - self.home.alt_m) * 1000),
            int(vn * 100), int(ve * 100), int(vd * 100), s.fleet.heading_cdeg[s.index])

    def gps_raw(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        if not self.autopilot.boot.has_fix(t):
            return M.MAVLink_gps_raw_int_message(round(t * 1e6), M.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, UINT16_MAX,
                                                 UINT16_MAX, UINT16_MAX, UINT16_MAX, 0)
        lat, lon, alt = _geodetic(s)
        speed, cog = s.fleet.ground
        return M.MAVLink_gps_raw_int_message(round(t * 1e6), M.GPS_FIX_TYPE_3D_FIX, lat, lon, int(alt * 1000),
                                             80, 120, int(speed[s.index] * 100), cog[s.index], 12)

    def home_position(self, t: float, s: PhysicalState) -> M.MAVLink_message | None:
        if t < self._origin_s:
            return None
        h = self.home
        return M.MAVLink_home_position_message(deg_e7(h.lat_deg), deg_e7(h.lon_deg),
                                               int(h.alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, round(t * 1e6))

    def gps_global_origin(self, t: float, s: PhysicalState) -> M.MAVLink_message | None:
        if t < self._origin_s:
            return None
        h = self.home
        return M.MAVLink_gps_global_origin_message(deg_e7(h.lat_deg), deg_e7(h.lon_deg),
                                                   int(h.alt_m * 1000), round(t * 1e6))

    def extended_sys_state(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.autopilot.landed_state))

    def battery_status(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        battery = self.battery
        volts, remaining = battery.voltage_and_remaining()
        cell_mv = int(volts / CELLS * 1000)
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX,
                                                [cell_mv] * CELLS + [UINT16_MAX] * (10 - CELLS),
                                                int(battery.current_a(s.thrust_n, self.autopilot.armed) * 100),
                                                int(battery.consumed_mah), -1, remaining)

    def system_time(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        return M.MAVLink_system_time_message(int((UNIX_EPOCH_OFFSET_S + t) * 1e6), round(t * 1000))

    def position_target(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        ref = self.reference
        n, e, d = enu_to_ned(ref.pos_m - self.home_enu_m)
        vn, ve, vd = enu_to_ned(ref.vel_mps)
        an, ae, ad = enu_to_ned(ref.acc_mps2)
        mask = 0 if ref.track_pos.all() else int(M.POSITION_TARGET_TYPEMASK_X_IGNORE
                                                 | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
                                                 | M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
        mask |= M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE if ref.track_yaw else M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        return M.MAVLink_position_target_local_ned_message(round(t * 1000), M.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                                                           vn, ve, vd, an, ae, ad, yaw_enu_to_ned_float(ref.yaw_rad),
                                                           yaw_rate_enu_to_ned(ref.yaw_rate_radps))

    def vfr_hud(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        speed = s.fleet.ground[0][s.index]
        throttle = int(min(100.0, 100.0 * s.thrust_n / (2 * 9.81)))
        _, _, alt = _geodetic(s)
        _, _, _, _, _, vd = s.fleet.local_ned[s.index]
        return M.MAVLink_vfr_hud_message(speed, speed, s.fleet.heading_cdeg[s.index] // 100, throttle, alt, -vd)

    def autopilot_version(self, t: float, s: PhysicalState) -> M.MAVLink_message:
        facts = self.autopilot.facts
        # The *_custom_version fields carry the firmware's git hash as 8 binary bytes (PX4 sends its
        # own; MAVSDK prints them as numbers): the simulated firmware has none, so they are zero.
        return M.MAVLink_autopilot_version_message(facts.capabilities, facts.flight_sw_version,
                                                   0, 0, 0, b"\x00" * 8, b"\x00" * 8,
                                                   b"\x00" * 8, 0, 0, 0x1000 + self.sysid, [0] * 18)
