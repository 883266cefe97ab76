"""One simulated vehicle on the wire: decodes MAVLink into autopilot calls, streams telemetry.

The endpoint owns the vehicle's link and its message-rate table; it reads the vehicle's
physical state from the fleet (sim time, fleet-frame ENU arrays) and never integrates
anything itself. Frame conversions happen here and only here: MAVLink local frames are NED
relative to the vehicle's home (= its local origin, as for a freshly booted autopilot), the
fleet frame is the paper's ENU relative to the fleet origin.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from protocol.dialect import mavlink
from protocol.frames import GeoPoint, enu_to_geodetic, enu_to_ned, geodetic_to_enu, ned_to_enu, used_fields
from protocol.link import Link
from protocol.params import decode_param_id, encode_param_id
from sitl_sim.autopilot import (ACCEPTED, DENIED, FORCE_MAGIC, UNSUPPORTED, Autopilot, ReferenceRow, Target,
                                VehicleView)
from sitl_sim.parameters import ParamRejected

logger = logging.getLogger(__name__)

M = mavlink
INT16_MAX = 32767
UINT16_MAX = 65535
# Battery: 4S LiPo, 5 Ah, 15 A at hover thrust, 0.5 A idle; voltage linear in charge.
BATTERY_CAPACITY_MAH = 5000.0
BATTERY_HOVER_CURRENT_A = 15.0
BATTERY_IDLE_CURRENT_A = 0.5
CELL_FULL_V, CELL_EMPTY_V, CELLS = 4.2, 3.5, 4
UNIX_EPOCH_OFFSET_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z: SYSTEM_TIME is sim time from there

STREAMED = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_ATTITUDE,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
            M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
            M.MAVLINK_MSG_ID_VFR_HUD)
# What PX4 streams on a GCS link unasked (intervals in s; PX4's "normal" mode, rounded).
PX4_DEFAULT_INTERVALS_S = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.05, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0, M.MAVLINK_MSG_ID_HOME_POSITION: 2.0, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0, M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.2,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.25,
}
# ArduCopter sends only HEARTBEAT until a GCS asks for streams.
ARDUPILOT_DEFAULT_INTERVALS_S = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0}
# ArduPilot's stream groups (REQUEST_DATA_STREAM ids and SR0_* parameters).
ARDUPILOT_STREAM_GROUPS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("SR0_EXT_STAT", (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                                          M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                                                          M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)),
    M.MAV_DATA_STREAM_POSITION: ("SR0_POSITION", (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                                  M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)),
    M.MAV_DATA_STREAM_EXTRA1: ("SR0_EXTRA1", (M.MAVLINK_MSG_ID_ATTITUDE,)),
    M.MAV_DATA_STREAM_EXTRA3: ("SR0_EXTRA3", (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                                              M.MAVLINK_MSG_ID_VFR_HUD)),
}
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


@dataclass
class PhysicalState:
    """The vehicle's state this tick, read from the fleet (fleet frame ENU, SI units)."""

    pos_m: np.ndarray
    vel_mps: np.ndarray
    euler_rad: np.ndarray  # paper convention: φ about x (east), θ about y (north), ψ from x, CCW
    rates_radps: np.ndarray
    thrust_n: float
    on_ground: bool


def enu_euler_to_ned(euler_rad: np.ndarray) -> tuple[float, float, float]:
    """Paper Euler angles to MAVLink ATTITUDE roll, pitch, yaw (NED, yaw from north, CW).

    In the model a positive θ accelerates along the heading (nose down) and a positive φ to
    the right of it, so roll_ned = φ, pitch_ned = −θ, yaw_ned = π/2 − ψ.
    """
    roll, pitch, yaw = float(euler_rad[0]), -float(euler_rad[1]), math.pi / 2 - float(euler_rad[2])
    return roll, pitch, (yaw + math.pi) % (2 * math.pi) - math.pi


class VehicleEndpoint:
    """MAVLink face of one vehicle: system id, link, message rates, protocol handlers."""

    def __init__(self, *, autopilot: Autopilot, link: Link, fleet_origin: GeoPoint,
                 clock: Callable[[], float], read_state: Callable[[], PhysicalState]) -> None:
        self.autopilot = autopilot
        self.link = link
        self.sysid = autopilot.system_id
        self.fleet_origin = fleet_origin
        self.home_enu_m = autopilot.home_enu_m
        lat, lon, alt = enu_to_geodetic(self.home_enu_m, fleet_origin)
        self.home = GeoPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt))
        self.clock = clock
        self.read_state = read_state
        self.reference = ReferenceRow(pos_m=self.home_enu_m.copy())
        self.rejected_packets = 0
        self.consumed_mah = 0.0
        self._last_battery_s = 0.0
        defaults = PX4_DEFAULT_INTERVALS_S if autopilot.family == "px4" else ARDUPILOT_DEFAULT_INTERVALS_S
        self._defaults = dict(defaults)
        self.intervals_s: dict[int, float] = dict(defaults)
        self._next_due_s: dict[int, float] = {msg_id: 0.0 for msg_id in self.intervals_s}
        self._builders: dict[int, Callable[[float, PhysicalState], mavlink.MAVLink_message]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat, M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position, M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self._origin,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status, M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self._position_target, M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
        }
        autopilot.params.on_change(self._param_changed)
        self._handlers: dict[int, Callable[[mavlink.MAVLink_message], None]] = {
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_local_target,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_global_target,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_mission_request_list,
        }

    # ----- receiving -----
    def on_message(self, msg: mavlink.MAVLink_message) -> None:
        """Link callback: dispatch one decoded message addressed to this vehicle."""
        handler = self._handlers.get(msg.get_msgId())
        if handler is None:
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        handler(msg)

    def _ack(self, msg: mavlink.MAVLink_message, command: int, result: int) -> None:
        self.link.send(M.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                     msg.get_srcComponent()))

    def _on_command_long(self, msg: mavlink.MAVLink_message) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._ack(msg, msg.command, self._command(msg.command, params))
        self._after_command(msg.command, params)

    def _on_command_int(self, msg: mavlink.MAVLink_message) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._ack(msg, msg.command, self._command(msg.command, params))
        self._after_command(msg.command, params)

    def _command(self, command: int, p: tuple[float, ...]) -> int:
        """Run one command and return its MAV_RESULT (exactly one ACK is sent by the caller)."""
        ap = self.autopilot
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                ap.say(M.MAV_SEVERITY_WARNING, "Arm: param1 must be 0 or 1")
                return DENIED
            return ap.arm(p[0] == 1.0, force=round(p[1]) == FORCE_MAGIC)
        if command == M.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(p[6], self.home.alt_m)
        if command == M.MAV_CMD_NAV_LAND:
            return ap.land()
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch()
        if command == M.MAV_CMD_DO_SET_MODE:
            try:
                mode = ap.mode_from_command(p)
            except ValueError as exc:
                ap.say(M.MAV_SEVERITY_WARNING, f"Mode change denied: {exc}")
                return DENIED
            return ap.set_mode(mode)
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), p[1])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return ACCEPTED if int(p[0]) in self._builders else DENIED
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return ACCEPTED
        if command == M.MAV_CMD_GET_HOME_POSITION:
            return ACCEPTED
        return UNSUPPORTED

    def _after_command(self, command: int, p: tuple[float, ...]) -> None:
        """Replies that follow their ACK (REQUEST_MESSAGE and friends)."""
        requested = {M.MAV_CMD_REQUEST_MESSAGE: int(p[0]) if math.isfinite(p[0]) else -1,
                     M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                     M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION}.get(command)
        if requested in self._builders:
            self._send_now(requested)
        self.flush_events()

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in self._builders or msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION or not math.isfinite(interval_us):
            self.autopilot.say(M.MAV_SEVERITY_WARNING, f"Message interval denied for id {msg_id}")
            return DENIED
        if interval_us < 0:
            self.intervals_s.pop(msg_id, None)
        elif interval_us == 0:
            default = self._defaults.get(msg_id)
            if default is None:
                self.intervals_s.pop(msg_id, None)
            else:
                self.intervals_s[msg_id] = default
        else:
            self.intervals_s[msg_id] = max(interval_us * 1e-6, 0.001)
        self._next_due_s[msg_id] = self.clock()
        return ACCEPTED

    def _on_set_mode(self, msg: mavlink.MAVLink_message) -> None:
        try:
            mode = self.autopilot.mode_from_set_mode(msg.base_mode, msg.custom_mode)
        except ValueError as exc:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, f"Mode change denied: {exc}")
            self.flush_events()
            return
        result = self.autopilot.set_mode(mode)
        # ArduPilot answers SET_MODE with a COMMAND_ACK for DO_SET_MODE; PX4 does too.
        self._ack(msg, M.MAV_CMD_DO_SET_MODE, result)
        self.flush_events()

    def _on_local_target(self, msg: mavlink.MAVLink_message) -> None:
        ap = self.autopilot
        if not ap.accepts_local_frame(msg.coordinate_frame):
            self._reject(f"Setpoint frame {msg.coordinate_frame} unsupported")
            return
        state = self.read_state()
        use = used_fields(msg.type_mask)
        pos = np.array([msg.x, msg.y, msg.z], float) if use.position else None
        vel = np.array([msg.vx, msg.vy, msg.vz], float) if use.velocity else None
        acc = np.array([msg.afx, msg.afy, msg.afz], float) if use.acceleration else None
        frame = msg.coordinate_frame
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            # Body axes turned by the heading only (forward, right, down), as both autopilots do.
            yaw_ned = enu_euler_to_ned(state.euler_rad)[2]
            c, s = math.cos(yaw_ned), math.sin(yaw_ned)
            turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            pos, vel, acc = (None if v is None else turn @ v for v in (pos, vel, acc))
        relative = frame != M.MAV_FRAME_LOCAL_NED
        target = Target(
            pos_m=None if pos is None else (state.pos_m if relative else self.home_enu_m) + ned_to_enu(pos),
            vel_mps=None if vel is None else ned_to_enu(vel),
            acc_mps2=None if acc is None else ned_to_enu(acc),
            yaw_rad=(math.pi / 2 - msg.yaw) if use.yaw else None,
            yaw_rate_radps=-msg.yaw_rate if use.yaw_rate else None)
        if not ap.offer_target(target):
            self._reject(None)

    def _on_global_target(self, msg: mavlink.MAVLink_message) -> None:
        if msg.coordinate_frame not in GLOBAL_FRAMES and not (
                self.autopilot.family == "ardupilot" and msg.coordinate_frame == M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            self._reject(f"Setpoint frame {msg.coordinate_frame} unsupported")
            return
        use = used_fields(msg.type_mask)
        pos = None
        if use.position:
            alt = msg.alt if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_INT else msg.alt + self.home.alt_m
            lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
            if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
                self._reject("Setpoint rejected: bad coordinates")
                return
            pos = geodetic_to_enu(lat, lon, alt, self.fleet_origin).reshape(3)
        target = Target(
            pos_m=pos,
            vel_mps=ned_to_enu(np.array([msg.vx, msg.vy, msg.vz], float)) if use.velocity else None,
            acc_mps2=ned_to_enu(np.array([msg.afx, msg.afy, msg.afz], float)) if use.acceleration else None,
            yaw_rad=(math.pi / 2 - msg.yaw) if use.yaw else None,
            yaw_rate_radps=-msg.yaw_rate if use.yaw_rate else None)
        if not self.autopilot.offer_target(target):
            self._reject(None)

    def _reject(self, text: str | None) -> None:
        self.rejected_packets += 1
        if text is not None:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, text)
        self.flush_events()

    def _param_value(self, name: str) -> mavlink.MAVLink_message:
        table = self.autopilot.params
        return M.MAVLink_param_value_message(encode_param_id(name), table[name], table.spec(name).param_type,
                                             len(table), table.index(name))

    def _on_param_request_list(self, msg: mavlink.MAVLink_message) -> None:
        for name in self.autopilot.params.names():
            self.link.send(self._param_value(name))

    def _on_param_request_read(self, msg: mavlink.MAVLink_message) -> None:
        table = self.autopilot.params
        if msg.param_index >= 0:
            if msg.param_index < len(table):
                self.link.send(self._param_value(table.name_at(msg.param_index)))
            return
        name = decode_param_id(msg.param_id)
        if name in table:
            self.link.send(self._param_value(name))

    def _on_param_set(self, msg: mavlink.MAVLink_message) -> None:
        name = decode_param_id(msg.param_id)
        table = self.autopilot.params
        try:
            table.set(name, float(msg.param_value), validate=self.validate_param)
        except ParamRejected as exc:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, f"Param rejected: {exc}")
            self.flush_events()
            if name not in table:
                return
        self.link.send(self._param_value(name))

    # Set by the fleet: cross-parameter checks (gains the physics rate can follow).
    validate_param: Callable[[str, float], None] | None = None

    def _param_changed(self, name: str, value: float) -> None:
        for param, msg_ids in ARDUPILOT_STREAM_GROUPS.values():
            if param == name:
                self._set_group_rate(msg_ids, value)

    def _set_group_rate(self, msg_ids: tuple[int, ...], rate_hz: float) -> None:
        now = self.clock()
        for msg_id in msg_ids:
            if rate_hz > 0:
                self.intervals_s[msg_id] = 1.0 / rate_hz
                self._next_due_s[msg_id] = now
            else:
                self.intervals_s.pop(msg_id, None)

    def _on_request_data_stream(self, msg: mavlink.MAVLink_message) -> None:
        # ArduPilot's legacy stream request; PX4 ignores it.
        if self.autopilot.family != "ardupilot":
            return
        rate = min(float(msg.req_message_rate), 50.0) if msg.start_stop else 0.0
        for stream_id, (param, _msg_ids) in ARDUPILOT_STREAM_GROUPS.items():
            if msg.req_stream_id in (M.MAV_DATA_STREAM_ALL, stream_id):
                self.autopilot.params.set(param, rate)

    def _on_timesync(self, msg: mavlink.MAVLink_message) -> None:
        if msg.tc1 == 0:
            self.link.send(M.MAVLink_timesync_message(int(self.clock() * 1e9), msg.ts1))

    def _on_mission_request_list(self, msg: mavlink.MAVLink_message) -> None:
        # No missions here; answering keeps ground stations from waiting for one.
        self.link.send(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                       getattr(msg, "mission_type", 0)))

    # ----- sending -----
    def flush_events(self) -> None:
        """Send the autopilot's pending events as STATUSTEXT."""
        ap = self.autopilot
        for severity, text in ap.events:
            self.link.send(M.MAVLink_statustext_message(severity, text.encode()[:50]))
        ap.events.clear()

    def _send_now(self, msg_id: int) -> None:
        self.link.send(self._builders[msg_id](self.clock(), self.read_state()))

    def send_due(self, now_s: float, state: PhysicalState) -> None:
        """Send every stream whose interval has elapsed, and pending STATUSTEXTs."""
        if self.autopilot.events:
            self.flush_events()
        for msg_id, interval in self.intervals_s.items():
            due = self._next_due_s.get(msg_id, 0.0)
            if now_s >= due:
                self.link.send(self._builders[msg_id](now_s, state))
                self._next_due_s[msg_id] = max(due + interval, now_s - interval)

    def account_battery(self, now_s: float, state: PhysicalState) -> None:
        """Drain the battery: current proportional to thrust, idle current when armed."""
        dt = now_s - self._last_battery_s
        self._last_battery_s = now_s
        self.consumed_mah += self._current_a(state) * dt / 3.6

    def _current_a(self, state: PhysicalState) -> float:
        if not self.autopilot.armed:
            return 0.0
        hover = 9.81 * 1.0
        return BATTERY_IDLE_CURRENT_A + BATTERY_HOVER_CURRENT_A * state.thrust_n / hover

    def _battery(self) -> tuple[float, int]:
        remaining = max(0.0, 1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH)
        volts = CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * remaining)
        return volts, int(round(remaining * 100))

    # Message builders: (sim time, state) -> message.
    def _heartbeat(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        ap = self.autopilot
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, ap.autopilot_type, ap.base_mode(),
                                           ap.custom_mode(), status, 3)

    def _sys_status(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        volts, remaining = self._battery()
        return M.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 200, int(volts * 1000),
                                            int(self._current_a(s) * 100), remaining, 0, 0, 0, 0, 0, 0)

    def _attitude(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        roll, pitch, yaw = enu_euler_to_ned(s.euler_rad)
        return M.MAVLink_attitude_message(int(t * 1000), roll, pitch, yaw, float(s.rates_radps[0]),
                                          -float(s.rates_radps[1]), -float(s.rates_radps[2]))

    def _local_position(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        n, e, d = enu_to_ned(s.pos_m - self.home_enu_m)
        vn, ve, vd = enu_to_ned(s.vel_mps)
        return M.MAVLink_local_position_ned_message(int(t * 1000), n, e, d, vn, ve, vd)

    def _geodetic(self, s: PhysicalState) -> tuple[int, int, float]:
        lat, lon, alt = enu_to_geodetic(s.pos_m, self.fleet_origin)
        return int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), float(alt)

    def _heading_cdeg(self, s: PhysicalState) -> int:
        return int(round(math.degrees(enu_euler_to_ned(s.euler_rad)[2]) * 100)) % 36000

    def _global_position(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        lat, lon, alt = self._geodetic(s)
        vn, ve, vd = enu_to_ned(s.vel_mps)
        return M.MAVLink_global_position_int_message(
            int(t * 1000), lat, lon, int(alt * 1000), int((alt - self.home.alt_m) * 1000),
            int(vn * 100), int(ve * 100), int(vd * 100), self._heading_cdeg(s))

    def _gps_raw(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        lat, lon, alt = self._geodetic(s)
        ground_speed = float(np.hypot(s.vel_mps[0], s.vel_mps[1]))
        cog = int(round(math.degrees(math.atan2(s.vel_mps[0], s.vel_mps[1])) * 100)) % 36000
        return M.MAVLink_gps_raw_int_message(int(t * 1e6), M.GPS_FIX_TYPE_3D_FIX, lat, lon, int(alt * 1000),
                                             80, 120, int(ground_speed * 100), cog, 12)

    def _home_position(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        h = self.home
        return M.MAVLink_home_position_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                               int(h.alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, int(t * 1e6))

    def _origin(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        h = self.home
        return M.MAVLink_gps_global_origin_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                                   int(h.alt_m * 1000), int(t * 1e6))

    def _extended_sys_state(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.autopilot.landed_state))

    def _battery_status(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        volts, remaining = self._battery()
        cell_mv = int(volts / CELLS * 1000)
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX,
                                                [cell_mv] * CELLS + [UINT16_MAX] * (10 - CELLS),
                                                int(self._current_a(s) * 100), int(self.consumed_mah), -1, remaining)

    def _system_time(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        return M.MAVLink_system_time_message(int((UNIX_EPOCH_OFFSET_S + t) * 1e6), int(t * 1000))

    def _position_target(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        ref = self.reference
        n, e, d = enu_to_ned(ref.pos_m - self.home_enu_m)
        vn, ve, vd = enu_to_ned(ref.vel_mps)
        an, ae, ad = enu_to_ned(ref.acc_mps2)
        mask = 0 if ref.track_pos.all() else int(M.POSITION_TARGET_TYPEMASK_X_IGNORE
                                                 | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
                                                 | M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
        mask |= M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE if ref.track_yaw else M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        return M.MAVLink_position_target_local_ned_message(int(t * 1000), M.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                                                           vn, ve, vd, an, ae, ad, math.pi / 2 - ref.yaw_rad,
                                                           -ref.yaw_rate_radps)

    def _vfr_hud(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        speed = float(np.hypot(s.vel_mps[0], s.vel_mps[1]))
        throttle = int(min(100.0, 100.0 * s.thrust_n / (2 * 9.81)))
        _, _, alt = self._geodetic(s)
        return M.MAVLink_vfr_hud_message(speed, speed, self._heading_cdeg(s) // 100, throttle, alt,
                                         float(s.vel_mps[2]))

    def _autopilot_version(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255 if self.autopilot.family == "px4" else (4 << 24) | (5 << 16)
        return M.MAVLink_autopilot_version_message(CAPABILITIES, version, 0, 0, 0, b"formati\x00", b"\x00" * 8,
                                                   b"\x00" * 8, 0, 0, 0x1000 + self.sysid, [0] * 18)
