"""One simulated vehicle on the wire: decodes MAVLink into autopilot calls, streams telemetry.

The endpoint owns the vehicle's link and its message-rate table; it reads the vehicle's
physical state from the fleet (sim time, fleet-frame ENU arrays) and never integrates
anything itself. Frame conversions happen here and only here: MAVLink local frames are NED
relative to the vehicle's home (= its local origin, as for a freshly booted autopilot), the
fleet frame is the paper's ENU relative to the fleet origin.

When the fleet signs (``sitl-fleet --signing-key``), the links drop unsigned commands before
they reach the endpoint; the endpoint only tells the ground station, in one STATUSTEXT every
:data:`SIGNING_REPORT_INTERVAL_S` at most, how many packets were dropped.
"""
from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable
from functools import cached_property

import numpy as np

from protocol.dialect import mavlink
from protocol.frames import (GeoPoint, body_ned_to_local_ned, body_rates_enu_to_ned, course_ned_rad, deg_e7,
                             deg_e7_array, deg_from_e7, enu_columns_to_ned, enu_to_geodetic, enu_to_ned,
                             euler_enu_to_ned, geodetic_to_enu, heading_cdeg, ned_to_enu, ned_to_enu_xyz, used_fields,
                             yaw_enu_to_ned_float, yaw_ned_to_enu_float, yaw_rate_enu_to_ned, yaw_rate_ned_to_enu)
from protocol.link import Link
from protocol.param_protocol import ParamEncoding, decode_param_id, decode_param_value, param_value_message
from protocol.ardupilot import MAX_STREAM_RATE_HZ
from protocol.autopilot_family import FORCE_ARM_MAGIC
from sitl_sim.autopilot import ACCEPTED, DENIED, UNSUPPORTED, Autopilot, ReferenceRow, Target
from sitl_sim.links import LinkGroup
from sitl_sim.param_table import ParamRejected

logger = logging.getLogger(__name__)

M = mavlink
INT16_MAX = 32767
UINT16_MAX = 65535
# Battery: 4S LiPo, 5 Ah, 15 A at hover thrust, 0.5 A idle; voltage linear in charge.
BATTERY_CAPACITY_MAH = 5000.0
BATTERY_HOVER_CURRENT_A = 15.0
BATTERY_IDLE_CURRENT_A = 0.5
CELL_FULL_V, CELL_EMPTY_V, CELLS = 4.2, 3.5, 4
HOVER_THRUST_N = 9.81 * 1.0  # the model's weight (1 kg): thrust at which the hover current flows
UNIX_EPOCH_OFFSET_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z: SYSTEM_TIME is sim time from there

STREAMED = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_ATTITUDE,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
            M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
            M.MAVLINK_MSG_ID_VFR_HUD)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
# At most one STATUSTEXT about packets dropped for their signature per this much sim time
# (one per packet would flood the link a ground station without the key is reading); the
# count is looked at every SIGNING_CHECK_INTERVAL_S, not every tick.
SIGNING_REPORT_INTERVAL_S = 5.0
SIGNING_CHECK_INTERVAL_S = 0.5
DUE_TOLERANCE_S = 1e-6
# The order of a tick's messages: the HEARTBEAT first (a ground station learns who speaks from it
# and drops what comes before), then the position reports, since an asyncio ground station (ours)
# reads one datagram per socket per pass of its event loop: a report queued behind an ATTITUDE
# would reach its control tick late. Ranks up to REPORT_RANK are what ``send_due(reports_only=True)``
# sends, so that the fleet can send every vehicle's reports before anyone's other streams.
_SEND_RANK = {M.MAVLINK_MSG_ID_HEARTBEAT: 0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1,
              M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1}
REPORT_RANK = 1
_POSITION_REPORT_IDS = frozenset(m for m, rank in _SEND_RANK.items() if rank == REPORT_RANK)  # LPN, GPI
_POSITION_VELOCITY_COLUMNS = (0, 6)  # where the model state holds (e, n, u) and (ve, vn, vu)


@functools.lru_cache(maxsize=16)
def _home_ned_offset(home_enu_bytes: bytes) -> np.ndarray:
    """(N, 6) from the bytes of the (N, 3) homes (fleet frame ENU): each home in NED and zero velocity,
    what :attr:`FleetTelemetry.local_ned` subtracts (the homes never move, so this is made once)."""
    home = np.frombuffer(home_enu_bytes).reshape(-1, 3)
    offset = np.hstack((enu_to_ned(home), np.zeros_like(home)))
    offset.setflags(write=False)
    return offset


def _aligned_due(now_s: float, interval_s: float) -> float:
    """The first multiple of ``interval_s`` of sim time at or after ``now_s``.

    A stream keeps its phase on the sim clock, whenever it was asked for: every vehicle then
    reports at the same instants, so a ground station ticking on one vehicle's reports finds
    every other vehicle's report of the same time.
    """
    return math.ceil(now_s / interval_s - DUE_TOLERANCE_S) * interval_s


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
    def local_ned(self) -> list[list[float]]:
        """Per vehicle (n, e, d, vn, ve, vd): LOCAL_POSITION_NED relative to its home, m and m/s."""
        # One gather and one multiply-add: this runs before every tick's position reports, on their path.
        offset = _home_ned_offset(np.ascontiguousarray(self.home_enu_m, dtype=float).tobytes())
        return (enu_columns_to_ned(self.state, _POSITION_VELOCITY_COLUMNS) - offset).tolist()

    @cached_property
    def _euler_ned_rad(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return euler_enu_to_ned(self.state[:, 3:6])

    @cached_property
    def attitude(self) -> list[list[float]]:
        """Per vehicle (roll, pitch, yaw, rollspeed, pitchspeed, yawspeed) in NED, see
        :func:`protocol.frames.euler_enu_to_ned`."""
        return np.column_stack((*self._euler_ned_rad, *body_rates_enu_to_ned(self.state[:, 9:12]))).tolist()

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


def battery_current_a(thrust_n: np.ndarray | float, armed: np.ndarray | bool) -> np.ndarray:
    """Battery current, A: the idle current plus a share of the hover current proportional to the
    rotor thrust (N) while armed, none disarmed; one vehicle's floats or a fleet's (N,) arrays."""
    return np.where(armed, BATTERY_IDLE_CURRENT_A + BATTERY_HOVER_CURRENT_A * np.asarray(thrust_n) / HOVER_THRUST_N,
                    0.0)


class VehicleEndpoint:
    """MAVLink face of one vehicle: system id, link, message rates, protocol handlers."""

    def __init__(self, *, autopilot: Autopilot, link: Link | LinkGroup, fleet_origin: GeoPoint,
                 clock: Callable[[], float], read_state: Callable[[], PhysicalState],
                 default_intervals_s: dict[int, float] | None = None,
                 read_consumed_mah: Callable[[], float] | None = None) -> None:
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
        self.position_report_s: float | None = None  # sim time of the last LOCAL_POSITION_NED/GLOBAL_POSITION_INT sent
        self._signing_rejects_reported = 0
        self._next_signing_report_s = 0.0
        self.read_consumed_mah = read_consumed_mah
        defaults = default_intervals_s if default_intervals_s is not None else autopilot.facts.default_intervals_s
        self._defaults = dict(defaults)
        self.intervals_s: dict[int, float] = dict(defaults)
        self._next_due_s: dict[int, float] = {msg_id: 0.0 for msg_id in self.intervals_s}
        self._next_any_due_s = 0.0  # the earliest of _next_due_s; -inf after a rate change
        self._stream_order: list[tuple[int, float]] | None = None  # intervals_s in _SEND_RANK order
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
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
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
            M.MAVLINK_MSG_ID_PING: self._on_ping,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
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

    def _on_heartbeat(self, msg: mavlink.MAVLink_message) -> None:
        # A ground station's heartbeat feeds the GCS failsafe (the autopilot decides whose counts).
        # With signing on, HEARTBEAT is read unsigned, but only a signed one may hold the failsafe
        # off: else anyone on the network could keep a vehicle whose GCS is gone from landing.
        if msg.get_srcSystem() == self.sysid:
            return
        if self.link.mav.signing.secret_key is not None and not msg.get_signed():
            return
        self.autopilot.heard_heartbeat(msg.get_srcSystem())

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
            # Unused params may be NaN (MAVSDK sends them so); NaN is "not forced".
            return ap.arm(p[0] == 1.0, force=math.isfinite(p[1]) and round(p[1]) == FORCE_ARM_MAGIC)
        if command == M.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(p[6], self.home.alt_m)
        if command == M.MAV_CMD_NAV_LAND:
            return ap.land()
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch()
        if command == M.MAV_CMD_DO_SET_MODE:
            try:
                mode = ap.facts.mode_from_command(p)
            except ValueError as exc:
                ap.say(M.MAV_SEVERITY_WARNING, f"Mode change denied: {exc}")
                return DENIED
            return ap.set_mode(mode)
        if command in (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE) and not math.isfinite(p[0]):
            ap.say(M.MAV_SEVERITY_WARNING, "Message id must be a number")
            return DENIED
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
        if msg_id in self.intervals_s:
            self._next_due_s[msg_id] = _aligned_due(self.clock(), self.intervals_s[msg_id])
        self._next_any_due_s = -math.inf
        self._stream_order = None
        return ACCEPTED

    def _on_set_mode(self, msg: mavlink.MAVLink_message) -> None:
        try:
            mode = self.autopilot.facts.mode_from_set_mode(msg.custom_mode)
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
        if msg.coordinate_frame not in ap.facts.local_frames:
            self._reject(f"Setpoint frame {msg.coordinate_frame} unsupported")
            return
        use = used_fields(msg.type_mask)
        frame = msg.coordinate_frame
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            state = self.read_state()
            ned = np.array((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz),
                           float).reshape(3, 3)
            with np.errstate(invalid="ignore", over="ignore"):  # NaN or huge setpoints are refused below
                ned = body_ned_to_local_ned(ned, float(euler_enu_to_ned(state.euler_rad)[2]))
            pos, vel, acc = ned_to_enu(ned)
            base = state.pos_m
        else:
            # Local NED, swapped to ENU as Python floats: a numpy frame conversion of the (3, 3)
            # block costs more than the rest of the setpoint (thousands a second in a big fleet).
            pos = np.array(ned_to_enu_xyz(msg.x, msg.y, msg.z)) if use.position else None
            vel = np.array(ned_to_enu_xyz(msg.vx, msg.vy, msg.vz)) if use.velocity else None
            acc = np.array(ned_to_enu_xyz(msg.afx, msg.afy, msg.afz)) if use.acceleration else None
            base = self.read_state().pos_m if frame == M.MAV_FRAME_LOCAL_OFFSET_NED else self.home_enu_m
        target = Target(
            pos_m=base + pos if use.position else None,
            vel_mps=vel if use.velocity else None,
            acc_mps2=acc if use.acceleration else None,
            yaw_rad=yaw_ned_to_enu_float(msg.yaw) if use.yaw else None,
            yaw_rate_radps=yaw_rate_ned_to_enu(msg.yaw_rate) if use.yaw_rate else None)
        if not ap.offer_target(target):
            self._reject(None)

    def _on_global_target(self, msg: mavlink.MAVLink_message) -> None:
        if msg.coordinate_frame not in self.autopilot.facts.global_frames:
            self._reject(f"Setpoint frame {msg.coordinate_frame} unsupported")
            return
        use = used_fields(msg.type_mask)
        pos = None
        if use.position:
            alt = msg.alt if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_INT else msg.alt + self.home.alt_m
            lat, lon = deg_from_e7(msg.lat_int), deg_from_e7(msg.lon_int)
            if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
                self._reject("Setpoint rejected: bad coordinates")
                return
            pos = geodetic_to_enu(lat, lon, alt, self.fleet_origin).reshape(3)
        target = Target(
            pos_m=pos,
            vel_mps=np.array(ned_to_enu_xyz(msg.vx, msg.vy, msg.vz), float) if use.velocity else None,
            acc_mps2=np.array(ned_to_enu_xyz(msg.afx, msg.afy, msg.afz), float) if use.acceleration else None,
            yaw_rad=yaw_ned_to_enu_float(msg.yaw) if use.yaw else None,
            yaw_rate_radps=yaw_rate_ned_to_enu(msg.yaw_rate) if use.yaw_rate else None)
        if not self.autopilot.offer_target(target):
            self._reject(None)

    def _reject(self, text: str | None) -> None:
        self.rejected_packets += 1
        if text is not None:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, text)
        self.flush_events()

    @property
    def param_encoding(self) -> ParamEncoding:
        """How integers ride in PARAM_VALUE's float: PX4 bytewise, ArduPilot C cast (see AUTOPILOT_VERSION)."""
        return self.autopilot.facts.param_encoding

    def _param_value(self, name: str) -> mavlink.MAVLink_message:
        table = self.autopilot.params
        return param_value_message(name, table[name], param_type=table.spec(name).param_type, index=table.index(name),
                                   count=len(table), encoding=self.param_encoding)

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
            value = decode_param_value(msg.param_value, table.spec(name).param_type, self.param_encoding) \
                if name in table else float(msg.param_value)
            table.set(name, value, validate=self.validate_param)
        except ParamRejected as exc:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, f"Param rejected: {exc}")
            self.flush_events()
            if name not in table:
                return
        self.link.send(self._param_value(name))

    # Set by the fleet: cross-parameter checks (gains the physics rate can follow).
    validate_param: Callable[[str, float], None] | None = None
    # Set by the fleet when the vehicle signs: packets its links dropped for their signature so far.
    count_signing_rejects: Callable[[], int] | None = None

    def _param_changed(self, name: str, value: float) -> None:
        for group in self.autopilot.facts.stream_groups:
            if group.rate_param == name:
                self._set_group_rate(group.message_ids, value)

    def _set_group_rate(self, msg_ids: tuple[int, ...], rate_hz: float) -> None:
        now = self.clock()
        for msg_id in msg_ids:
            if rate_hz > 0:
                self.intervals_s[msg_id] = 1.0 / rate_hz
                self._next_due_s[msg_id] = _aligned_due(now, 1.0 / rate_hz)
            else:
                self.intervals_s.pop(msg_id, None)
        self._next_any_due_s = -math.inf
        self._stream_order = None

    def _on_request_data_stream(self, msg: mavlink.MAVLink_message) -> None:
        # ArduPilot's legacy stream request; a family without stream groups (PX4) ignores it.
        rate = min(float(msg.req_message_rate), MAX_STREAM_RATE_HZ) if msg.start_stop else 0.0
        for group in self.autopilot.facts.stream_groups:
            if msg.req_stream_id in (M.MAV_DATA_STREAM_ALL, group.stream_id):
                self.autopilot.params.set(group.rate_param, rate)

    def _on_timesync(self, msg: mavlink.MAVLink_message) -> None:
        if msg.tc1 == 0:
            self.link.send(M.MAVLink_timesync_message(int(self.clock() * 1e9), msg.ts1))

    def _on_ping(self, msg: mavlink.MAVLink_message) -> None:
        # A ping request (target 0/0) is answered with the same time and sequence, addressed back.
        if msg.target_system == 0 and msg.target_component == 0:
            self.link.send(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_ftp(self, msg: mavlink.MAVLink_message) -> None:
        # No file system: sessions close fine, everything else is "file not found" (MAVLink FTP),
        # so MAVProxy and QGroundControl fall back to the parameter protocol at once.
        request = bytes(msg.payload)
        seq = int.from_bytes(request[0:2], "little")
        session, opcode = request[2], request[3]
        closing = opcode in (M.MAV_FTP_OPCODE_TERMINATESESSION, M.MAV_FTP_OPCODE_RESETSESSION)
        reply_opcode = M.MAV_FTP_OPCODE_ACK if closing else M.MAV_FTP_OPCODE_NAK
        data = b"" if closing else bytes([M.MAV_FTP_ERR_FILENOTFOUND])
        header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, reply_opcode, len(data), opcode, 0, 0])
        payload = header + bytes(4) + data
        self.link.send(M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                list(payload.ljust(251, b"\x00"))))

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

    def send_due(self, now_s: float, state: PhysicalState, *, reports_only: bool = False) -> None:
        """Send pending STATUSTEXTs, then every stream whose interval has elapsed; with
        ``reports_only``, only the HEARTBEAT and position reports (a later call sends the rest).
        The STATUSTEXTs go first so that a mode change's reason comes before the HEARTBEAT showing it."""
        if not reports_only and self.count_signing_rejects is not None and now_s >= self._next_signing_report_s:
            self._report_signing_rejects(now_s)
        if self.autopilot.events:
            self.flush_events()
        # Sim time is a sum of physics steps: a stream due on a tick may read a rounding error late.
        if now_s < self._next_any_due_s - DUE_TOLERANCE_S:
            return  # nothing due (at 40 Hz and 20 Hz streams, every other tick)
        next_due = self._next_due_s
        earliest = math.inf
        order = self._stream_order
        if order is None:
            order = self._stream_order = sorted(self.intervals_s.items(),
                                                key=lambda item: _SEND_RANK.get(item[0], REPORT_RANK + 1))
        for msg_id, interval in order:
            if reports_only and _SEND_RANK.get(msg_id, REPORT_RANK + 1) > REPORT_RANK:
                return  # the rest is still due, so _next_any_due_s lets the full call through
            due = next_due.get(msg_id, 0.0)
            if now_s >= due - DUE_TOLERANCE_S:
                self.link.send(self._builders[msg_id](now_s, state))
                due = next_due[msg_id] = max(due + interval, now_s - interval)
                if msg_id in _POSITION_REPORT_IDS:
                    self.position_report_s = now_s
            earliest = min(earliest, due)
        self._next_any_due_s = earliest

    def _report_signing_rejects(self, now_s: float) -> None:
        """Say how many unsigned, wrongly signed or replayed packets were dropped since the last report."""
        assert self.count_signing_rejects is not None
        total = self.count_signing_rejects()
        if total > self._signing_rejects_reported:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, f"Signing: rejected {total - self._signing_rejects_reported} "
                                                       "unsigned/bad packets")
            self._signing_rejects_reported = total
            self._next_signing_report_s = now_s + SIGNING_REPORT_INTERVAL_S
        else:
            self._next_signing_report_s = now_s + SIGNING_CHECK_INTERVAL_S

    @property
    def consumed_mah(self) -> float:
        """Charge drawn so far, mAh (the fleet integrates :func:`battery_current_a` every tick)."""
        return 0.0 if self.read_consumed_mah is None else self.read_consumed_mah()

    def _current_a(self, state: PhysicalState) -> float:
        return float(battery_current_a(state.thrust_n, self.autopilot.armed))

    def _battery(self) -> tuple[float, int]:
        remaining = max(0.0, 1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH)
        volts = CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * remaining)
        return volts, int(round(remaining * 100))

    # Message builders: (sim time, state) -> message.
    def _heartbeat(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        ap = self.autopilot
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, ap.facts.mav_autopilot, ap.base_mode(),
                                           ap.custom_mode(), status, 3)

    def _sys_status(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        volts, remaining = self._battery()
        return M.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 200, int(volts * 1000),
                                            int(self._current_a(s) * 100), remaining, 0, 0, 0, 0, 0, 0)

    def _attitude(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        return M.MAVLink_attitude_message(round(t * 1000), *s.fleet.attitude[s.index])

    def _local_position(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        return M.MAVLink_local_position_ned_message(round(t * 1000), *s.fleet.local_ned[s.index])

    def _geodetic(self, s: PhysicalState) -> tuple[int, int, float]:
        lat, lon, alt = s.fleet.geodetic
        return lat[s.index], lon[s.index], alt[s.index]

    def _global_position(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        lat, lon, alt = self._geodetic(s)
        _, _, _, vn, ve, vd = s.fleet.local_ned[s.index]
        return M.MAVLink_global_position_int_message(
            round(t * 1000), lat, lon, int(alt * 1000), int((alt - self.home.alt_m) * 1000),
            int(vn * 100), int(ve * 100), int(vd * 100), s.fleet.heading_cdeg[s.index])

    def _gps_raw(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        lat, lon, alt = self._geodetic(s)
        speed, cog = s.fleet.ground
        return M.MAVLink_gps_raw_int_message(round(t * 1e6), M.GPS_FIX_TYPE_3D_FIX, lat, lon, int(alt * 1000),
                                             80, 120, int(speed[s.index] * 100), cog[s.index], 12)

    def _home_position(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        h = self.home
        return M.MAVLink_home_position_message(deg_e7(h.lat_deg), deg_e7(h.lon_deg),
                                               int(h.alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, round(t * 1e6))

    def _origin(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        h = self.home
        return M.MAVLink_gps_global_origin_message(deg_e7(h.lat_deg), deg_e7(h.lon_deg),
                                                   int(h.alt_m * 1000), round(t * 1e6))

    def _extended_sys_state(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.autopilot.landed_state))

    def _battery_status(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        volts, remaining = self._battery()
        cell_mv = int(volts / CELLS * 1000)
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX,
                                                [cell_mv] * CELLS + [UINT16_MAX] * (10 - CELLS),
                                                int(self._current_a(s) * 100), int(self.consumed_mah), -1, remaining)

    def _system_time(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        return M.MAVLink_system_time_message(int((UNIX_EPOCH_OFFSET_S + t) * 1e6), round(t * 1000))

    def _position_target(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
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

    def _vfr_hud(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        speed = s.fleet.ground[0][s.index]
        throttle = int(min(100.0, 100.0 * s.thrust_n / (2 * 9.81)))
        _, _, alt = self._geodetic(s)
        _, _, _, _, _, vd = s.fleet.local_ned[s.index]
        return M.MAVLink_vfr_hud_message(speed, speed, s.fleet.heading_cdeg[s.index] // 100, throttle, alt, -vd)

    def _autopilot_version(self, t: float, s: PhysicalState) -> mavlink.MAVLink_message:
        facts = self.autopilot.facts
        return M.MAVLink_autopilot_version_message(CAPABILITIES | facts.param_capabilities, facts.flight_sw_version,
                                                   0, 0, 0, b"formati\x00", b"\x00" * 8,
                                                   b"\x00" * 8, 0, 0, 0x1000 + self.sysid, [0] * 18)
