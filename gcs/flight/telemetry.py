"""What one autopilot reports, decoded: its identity, modes, positions in the fleet frame, health.

Frames. Every vehicle reports LOCAL_POSITION_NED relative to its own local origin (the EKF
origin, GPS_GLOBAL_ORIGIN; HOME_POSITION minus its local offset when the origin is not
known). :class:`VehicleTelemetry` places that origin in the fleet frame (the paper's ENU,
metres from the scenario origin) with :func:`protocol.frames.geodetic_to_enu`, so its fleet
position is ``origin_enu_m + ned_to_enu(local NED)``.

Time. Each time-stamped message advances the vehicle's clock
(:class:`gcs.flight.vehicle_clock.VehicleClock`); a HEARTBEAT, which carries no timestamp, is
dated by the newest vehicle time seen so far.

Telemetry that cannot be right is ignored, never acted on, the state keeping what it had, and
counted in ``rejected_messages`` (with a warning at most every :data:`REJECT_REPORT_INTERVAL_S`):
NaN, a position off the globe, and what :mod:`gcs.flight.plausibility` says no vehicle can
report (a position or speed beyond its bounds, a position further from the last than the
vehicle could have flown, a clock running backwards with no reboot evident), and a HEARTBEAT
whose autopilot or vehicle type is not the one the vehicle was bound with.
"""
from __future__ import annotations

import collections
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs.flight.plausibility import (REORDER_TOLERANCE_S, ClockCheck, PositionCheck, Vector, attitude_problem,
                                    position_bound_problem)
from gcs.flight.vehicle_clock import VehicleClock
from protocol.dialect import mavlink
from protocol.frames import GeoPoint, deg_from_e7, geodetic_to_enu, ned_to_enu
from protocol.link import Message
from protocol.link_stats import DropReport

logger = logging.getLogger(__name__)

STATUSTEXT_HISTORY = 32
REJECT_REPORT_INTERVAL_S = 5.0  # at most one warning per vehicle this often about telemetry it ignored, wall s

# HEARTBEAT types that are never the vehicle's autopilot, even with ``autopilot`` set.
NON_VEHICLE_TYPES = frozenset({
    mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_TYPE_CAMERA,
    mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_ANTENNA_TRACKER, mavlink.MAV_TYPE_ODID,
})


def is_autopilot_heartbeat(msg: Message) -> bool:
    """A HEARTBEAT from a vehicle's autopilot (not a GCS, camera, gimbal, companion, ...)."""
    return (msg.get_type() == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
            and msg.type not in NON_VEHICLE_TYPES)


@dataclass(frozen=True)
class LocalPosition:
    """LOCAL_POSITION_NED: vehicle time (s), position (m) and velocity (m/s) in its local NED frame."""

    time_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray


@dataclass(frozen=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT: vehicle time (s), WGS-84 position (alt AMSL, m), height above home (m)."""

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float


@dataclass(frozen=True)
class StatusText:
    """One STATUSTEXT: MAV_SEVERITY and text."""

    severity: int
    text: str

    def __str__(self) -> str:
        return self.text


class VehicleTelemetry:
    """The state one autopilot has reported, decoded from its messages (:data:`DECODERS`); no I/O.

    Args:
        url: the link's connection string (names the vehicle until its system id is known).
        fleet_origin: geodetic origin of the fleet frame.
    """

    def __init__(self, url: str, *, fleet_origin: GeoPoint) -> None:
        self.url = url
        self.fleet_origin = fleet_origin
        self.clock = VehicleClock()
        self.network = ""  # the MAVLink network of its link (gcs.flight.roster); "" with one network
        self.system_id: int | None = None
        self.component_id: int | None = None
        self.autopilot = mavlink.MAV_AUTOPILOT_INVALID
        self.mav_type = mavlink.MAV_TYPE_GENERIC
        self.base_mode = 0
        self.custom_mode = 0
        self.system_status = mavlink.MAV_STATE_UNINIT
        self.landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self.local_position: LocalPosition | None = None
        self.global_position: GlobalPosition | None = None
        self.gps_origin: GeoPoint | None = None
        self.home: GeoPoint | None = None
        self.home_local_ned_m: np.ndarray | None = None
        self.origin_enu_m: np.ndarray | None = None
        self.origin_from_home = True  # place the origin from home when GPS_GLOBAL_ORIGIN is unknown
        self.tilt_rad: float | None = None
        self.battery_remaining_pct: int | None = None
        self.battery_voltage_v: float | None = None
        self.gps_fix_type = mavlink.GPS_FIX_TYPE_NO_GPS
        self.satellites_visible: int | None = None
        self.heartbeat_time_s: float | None = None  # vehicle time of the latest HEARTBEAT
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=STATUSTEXT_HISTORY)
        self.statustext_count = 0
        self.position_updates = 0
        self.rejected_messages = 0
        self.last_heard_wall_s = time.monotonic()  # when the vehicle last sent anything we took
        self.rx_wall_s = self.last_heard_wall_s  # when the message being decoded arrived
        self._clock_check = ClockCheck()
        self._position_check = PositionCheck()
        self._reject_report: DropReport | None = None

    @property
    def name(self) -> str:
        """``URL (system N)`` (``URL (network NAME, system N)`` with several networks) once the system id
        is known, else the URL."""
        if self.system_id is None:
            return self.url
        return f"{self.url} ({f'network {self.network}, ' if self.network else ''}system {self.system_id})"

    @property
    def time_s(self) -> float | None:
        """The newest vehicle time heard, s (None before any time-stamped message)."""
        return self.clock.time_s

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def pos_m(self) -> np.ndarray | None:
        """Latest position in the fleet frame (ENU), m; None until position and origin are known."""
        if self.local_position is None or self.origin_enu_m is None:
            return None
        return self.origin_enu_m + ned_to_enu(self.local_position.pos_ned_m)

    @property
    def vel_mps(self) -> np.ndarray | None:
        """Latest velocity in the fleet frame (ENU), m/s."""
        return None if self.local_position is None else ned_to_enu(self.local_position.vel_ned_mps)

    @property
    def last_statustext(self) -> StatusText | None:
        return self.statustexts[-1] if self.statustexts else None

    def status_hint(self, since: int | None = None) -> str:
        """``; vehicle says: '<text>'; '<text>'``: the STATUSTEXTs after the ``since``-th (count of
        ``statustext_count``), or the latest one; nothing if there is none."""
        if since is None:
            texts = [self.last_statustext] if self.last_statustext is not None else []
        else:
            texts = list(self.statustexts)[max(0, len(self.statustexts) - (self.statustext_count - since)):]
        return f"; vehicle says: {'; '.join(repr(t.text) for t in texts)}" if texts else ""

    def decode_statustext(self, msg: Message) -> None:
        self.statustexts.append(StatusText(msg.severity, msg.text))
        self.statustext_count += 1

    def decode_heartbeat(self, msg: Message) -> bool:
        """Take a HEARTBEAT; False (rejected) if its autopilot or type is not the bound vehicle's."""
        if self.system_id is not None and (msg.autopilot, msg.type) != (self.autopilot, self.mav_type):
            self._reject(msg.get_type(), f"autopilot {msg.autopilot} type {msg.type}, but the vehicle was bound as "
                              f"autopilot {self.autopilot} type {self.mav_type}")
            return False
        self.heartbeat_time_s = self.clock.time_s
        self.base_mode = msg.base_mode
        self.custom_mode = msg.custom_mode
        self.system_status = msg.system_status
        return True

    def decode_local_position(self, msg: Message) -> float | None:
        """Take a LOCAL_POSITION_NED; returns its vehicle time, s (None: rejected)."""
        return self.take_local_position(msg.time_boot_ms, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))

    def take_local_position(self, time_boot_ms: int, pos_ned_m: Vector, vel_ned_mps: Vector) -> float | None:
        """Take a LOCAL_POSITION_NED's fields (vehicle time ms, local NED position m and velocity m/s),
        however it was decoded; returns its vehicle time, s (None: rejected)."""
        problem = position_bound_problem(pos_ned_m, vel_ned_mps)
        if problem is not None:
            self._reject("LOCAL_POSITION_NED", problem)
            return None
        t = self._stamp(time_boot_ms, "LOCAL_POSITION_NED")
        if t is None:
            return None
        problem = self._position_check.problem(t, pos_ned_m)
        if problem is not None:
            self._reject("LOCAL_POSITION_NED", problem)
            return None
        t = self.clock.advance(time_boot_ms, self.rx_wall_s)
        self.local_position = LocalPosition(time_s=t, pos_ned_m=np.array(pos_ned_m), vel_ned_mps=np.array(vel_ned_mps))
        self.position_updates += 1
        return t

    def decode_global_position(self, msg: Message) -> None:
        if _geo_point(msg.lat, msg.lon, msg.alt) is None:
            self._reject(msg.get_type(), "position off the globe")
            return
        t = self._stamp(msg.time_boot_ms, msg.get_type())
        if t is None:
            return
        self.global_position = GlobalPosition(time_s=self.clock.advance(msg.time_boot_ms, self.rx_wall_s),
                                              lat_deg=deg_from_e7(msg.lat), lon_deg=deg_from_e7(msg.lon), alt_m=msg.alt * 1e-3,
                                              relative_alt_m=msg.relative_alt * 1e-3)

    def decode_attitude(self, msg: Message) -> None:
        self.take_attitude(msg.time_boot_ms, msg.roll, msg.pitch)

    def take_attitude(self, time_boot_ms: int, roll_rad: float, pitch_rad: float) -> None:
        """Take an ATTITUDE's fields (vehicle time ms, roll and pitch rad), however it was decoded."""
        problem = attitude_problem(roll_rad, pitch_rad)
        if problem is not None:
            self._reject("ATTITUDE", problem)
            return
        if self._stamp(time_boot_ms, "ATTITUDE") is None:
            return
        self.clock.advance(time_boot_ms, self.rx_wall_s)
        self.tilt_rad = math.acos(max(-1.0, min(1.0, math.cos(roll_rad) * math.cos(pitch_rad))))

    def decode_gps_origin(self, msg: Message) -> None:
        origin = _geo_point(msg.latitude, msg.longitude, msg.altitude)
        if origin is None:
            self._reject(msg.get_type(), "origin off the globe")
            return
        self.gps_origin = origin
        self._place_origin()

    def decode_home(self, msg: Message) -> None:
        home = _geo_point(msg.latitude, msg.longitude, msg.altitude)
        if home is None or not _finite(msg.x, msg.y, msg.z):
            self._reject(msg.get_type(), "home off the globe or its local position not finite")
            return
        self.home = home
        self.home_local_ned_m = np.array([msg.x, msg.y, msg.z])
        self._place_origin()

    def decode_extended_sys_state(self, msg: Message) -> None:
        self.landed_state = msg.landed_state

    def decode_sys_status(self, msg: Message) -> None:
        self.battery_remaining_pct = msg.battery_remaining if msg.battery_remaining >= 0 else None
        self.battery_voltage_v = msg.voltage_battery * 1e-3 if msg.voltage_battery != 0xFFFF else None

    def decode_gps_raw(self, msg: Message) -> None:
        self.gps_fix_type = msg.fix_type
        self.satellites_visible = msg.satellites_visible if msg.satellites_visible != 255 else None

    def _stamp(self, time_boot_ms: int, kind: str) -> float | None:
        """The vehicle time of a time-stamped message of type ``kind`` (its ``time_boot_ms``), s; None
        (rejected) if its clock ran backwards with no reboot evident. A reboot evident restarts the
        clock and the position check."""
        t = time_boot_ms * 1e-3
        newest_s = self.clock.time_s
        problem = self._clock_check.problem(t, newest_s)
        if problem is not None:
            self._reject(kind, problem)
            return None
        if newest_s is not None and t < newest_s - REORDER_TOLERANCE_S:
            logger.warning("%s: its clock went back from %.3f s to %.3f s and runs on from there: it rebooted",
                           self.name, newest_s, t)
            self.clock.restart()
            self._position_check.restart()
        return t

    def _reject(self, kind: str, why: str) -> None:
        """Ignore one impossible message of type ``kind`` (the state keeps what it had) and count it;
        logged once in a while."""
        self.rejected_messages += 1
        if self._reject_report is None:
            self._reject_report = DropReport("{name}: ignored {count} messages no vehicle can send{since}, the latest "
                                             "{kind}: {why}", interval_s=REJECT_REPORT_INTERVAL_S, log=logger)
        self._reject_report.count(self.rx_wall_s, name=self.name, kind=kind, why=why)

    def _place_origin(self) -> None:
        """The local NED origin in the fleet frame: GPS_GLOBAL_ORIGIN, else (if ``origin_from_home``)
        home minus its local offset."""
        if self.gps_origin is not None:
            o = self.gps_origin
            origin = geodetic_to_enu(o.lat_deg, o.lon_deg, o.alt_m, self.fleet_origin)
        elif self.origin_from_home and self.home is not None and self.home_local_ned_m is not None:
            h = self.home
            origin = geodetic_to_enu(h.lat_deg, h.lon_deg, h.alt_m, self.fleet_origin) - ned_to_enu(self.home_local_ned_m)
        else:
            return
        self.origin_enu_m = np.asarray(origin, dtype=float).reshape(3)


# The decoder of each message type the state uses, by MAVLink name. STATUSTEXT is not here: it
# is taken from any component of the vehicle, the others only from its autopilot (gcs.flight.vehicle).
DECODERS: dict[str, Callable[[VehicleTelemetry, Message], object]] = {
    "HEARTBEAT": VehicleTelemetry.decode_heartbeat, "LOCAL_POSITION_NED": VehicleTelemetry.decode_local_position,
    "GLOBAL_POSITION_INT": VehicleTelemetry.decode_global_position, "ATTITUDE": VehicleTelemetry.decode_attitude,
    "GPS_GLOBAL_ORIGIN": VehicleTelemetry.decode_gps_origin, "HOME_POSITION": VehicleTelemetry.decode_home,
    "EXTENDED_SYS_STATE": VehicleTelemetry.decode_extended_sys_state,
    "SYS_STATUS": VehicleTelemetry.decode_sys_status, "GPS_RAW_INT": VehicleTelemetry.decode_gps_raw,
}


def _finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


def _geo_point(lat_e7: int, lon_e7: int, alt_mm: int) -> GeoPoint | None:
    """The GeoPoint of MAVLink's integer position (degE7, degE7, mm), None if it is off the globe."""
    try:
        return GeoPoint(deg_from_e7(lat_e7), deg_from_e7(lon_e7), alt_mm * 1e-3)
    except ValueError:
        return None
