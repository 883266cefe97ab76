"""Vehicles on MAVLink links: their telemetry in the one fleet frame, setpoints in their own.

A :class:`Fleet` opens one link per vehicle, sends the ground station's HEARTBEAT on each
(1 Hz, MAV_TYPE_GCS, system id 255 unless told otherwise), and binds each link to the first
autopilot that answers on it: a HEARTBEAT whose ``autopilot`` is not MAV_AUTOPILOT_INVALID
and whose ``type`` is a vehicle, not a GCS, camera, gimbal or companion computer. From then
on a :class:`Vehicle` keeps the state of that (system id, component id) and ignores everyone
else. Two links reaching one system id, or an autopilot using the GCS's own id, are refused.

Control. Once airborne under the ground station's setpoints a vehicle has a ``guard`` (set
by its adapter) checked on every HEARTBEAT; when it reports a problem (the pilot switched
modes, a failsafe, disarmed) the vehicle is *released*: no setpoint is sent to it again, so
the ground station never fights the pilot or the autopilot's own failsafe.

Frames. Every vehicle reports LOCAL_POSITION_NED relative to its own local origin (the EKF
origin, GPS_GLOBAL_ORIGIN; HOME_POSITION minus its local offset when the origin is not
known). The vehicle places that origin in the fleet frame (the paper's ENU, metres from the
scenario origin) with :func:`protocol.frames.geodetic_to_enu`, so its fleet position is
``origin_enu_m + ned_to_enu(local NED)``. Setpoints go the other way, into the vehicle's
local NED frame.

Time. Waits that are about the vehicle (a climb, a mode change seen in HEARTBEAT) are
measured on the vehicle's own clock, the newest ``time_boot_ms`` it sent, so a simulated
fleet at any speed-up behaves the same. A wall-clock guard fails every wait when the vehicle
has been silent for ``silence_timeout_s``.

Signing. With a ``signing_key`` every link signs all it sends (MAVLink 2, link id = the
link's index, so each link is its own stream) and accepts only correctly signed, fresh
packets: HEARTBEAT included. A vehicle that has the key signs everything anyway, so an
unsigned heartbeat could only come from a vehicle without the key or from someone else on
the network; a forged one could bind a link to an impostor, or (its armed and mode bits)
release a vehicle mid-flight or hide a real failsafe from the guard. A vehicle without the
key, or with another one, is therefore never bound; :class:`NoHeartbeat` then says how
many of its packets were dropped and why. Without a key, a vehicle that signs is bound
(its packets read fine) with a warning that it will ignore our commands.
"""
from __future__ import annotations

import asyncio
import collections
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from protocol.dialect import mavlink
from protocol.frames import (GeoPoint, deg_from_e7, enu_to_ned, geodetic_to_enu, ned_to_enu,
                             position_target_type_mask)
from protocol.link import Link, LinkTimeout, Message, PacketTap, open_link
from protocol.signing import SigningConfig

logger = logging.getLogger(__name__)

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
GCS_HEARTBEAT_INTERVAL_S = 1.0  # of each vehicle's own time (wall time while its clock is unknown or stopped)
DEFAULT_HEARTBEAT_TIMEOUT_S = 10.0
DEFAULT_SILENCE_TIMEOUT_S = 5.0
# Warn when two setpoints are further apart in vehicle time than this share of the autopilot's
# setpoint timeout: the vehicle is about to fail over (the ground station is falling behind).
SETPOINT_GAP_WARNING_FRACTION = 0.5
STATUSTEXT_HISTORY = 32
_WATCHDOG_PERIOD_S = 0.25
CLOCK_RATE_WINDOW_S = 1.0  # wall seconds over which the vehicle's clock rate is measured
MIN_WALL_TIMEOUT_S = 0.1  # a loopback round trip on a busy machine stays well within this

# HEARTBEAT types that are never the vehicle's autopilot, even with ``autopilot`` set.
NON_VEHICLE_TYPES = frozenset({
    mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_TYPE_CAMERA,
    mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_ANTENNA_TRACKER, mavlink.MAV_TYPE_ODID,
})
# Position, velocity and acceleration used; yaw and yaw rate ignored (the vehicle holds its heading).
SETPOINT_TYPE_MASK = position_target_type_mask(position=True, velocity=True, acceleration=True, yaw=False,
                                               yaw_rate=False)
# Setpoints are local NED, relative to the vehicle's EKF origin (GPS_GLOBAL_ORIGIN), in both families.
SETPOINT_FRAME = mavlink.MAV_FRAME_LOCAL_NED

Condition = Callable[["Vehicle"], bool]
Problem = Callable[["Vehicle"], str | None]
SetpointSource = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


class VehicleError(Exception):
    """A vehicle cannot be reached, refuses, or misbehaves; the message names it."""


class NoHeartbeat(VehicleError):
    """No autopilot heartbeat arrived on a link in time."""


class DuplicateSystemId(VehicleError):
    """Two links reach autopilots with the same system id."""


class VehicleTimeout(VehicleError):
    """A state the vehicle should reach (a mode, an altitude, disarmed) did not come in time."""


class TelemetryLost(VehicleError):
    """The vehicle went silent."""


class VehicleFailed(VehicleError):
    """The vehicle left the expected state while we waited (disarmed, changed mode)."""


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


class _Wait:
    """A pending :meth:`Vehicle.when`."""

    __slots__ = ("condition", "problem", "future", "deadline_s", "what", "timeout_s")

    def __init__(self, condition: Condition, problem: Problem | None, future: asyncio.Future[None],
                 deadline_s: float, what: str, timeout_s: float) -> None:
        self.condition = condition
        self.problem = problem
        self.future = future
        self.deadline_s = deadline_s
        self.what = what
        self.timeout_s = timeout_s


class Vehicle:
    """One autopilot on one link: telemetry state, fleet-frame position, setpoint output.

    Create it with :meth:`open`; :class:`Fleet` does that and binds it to an autopilot.

    Args:
        url: the link's connection string (names the vehicle in errors until bound).
        fleet_origin: geodetic origin of the fleet frame.
        expected_system_id: bind only to this system id (None: the first autopilot heard).
        silence_timeout_s: wall seconds without a message after which waits fail.
    """

    def __init__(self, url: str, *, fleet_origin: GeoPoint, expected_system_id: int | None = None,
                 silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S) -> None:
        self.url = url
        self.fleet_origin = fleet_origin
        self.expected_system_id = expected_system_id
        self.silence_timeout_s = silence_timeout_s
        self.link: Link | None = None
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
        self.tilt_rad: float | None = None
        self.battery_remaining_pct: int | None = None
        self.battery_voltage_v: float | None = None
        self.time_s: float | None = None
        self.heartbeat_time_s: float | None = None  # vehicle time of the latest HEARTBEAT
        self.on_update: Callable[[Vehicle], None] | None = None  # called with self after every message
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=STATUSTEXT_HISTORY)
        self.statustext_count = 0
        self.position_updates = 0
        self.rejected_messages = 0  # telemetry from the vehicle that cannot be right (NaN, off the globe), ignored
        self.setpoints_sent = 0
        self.setpoint_timeout_s: float | None = None  # the autopilot's setpoint-loss timeout, set by its adapter
        self.longest_setpoint_gap_s = 0.0
        self._last_setpoint_s: float | None = None
        self.heard_system_ids: set[int] = set()
        self.heard_others: dict[tuple[int, int], int] = {}  # (system, component) -> MAV_TYPE, before binding
        self.gps_fix_type = mavlink.GPS_FIX_TYPE_NO_GPS
        self.satellites_visible: int | None = None
        self.origin_from_home = True
        self.guard: Problem | None = None
        self.released: str | None = None
        self._last_rx_wall_s = time.monotonic()
        self._clock_wall_s = math.inf  # when the vehicle's clock last advanced (wall time)
        self.clock_rate = 1.0  # vehicle seconds per wall second, measured (a sped-up SITL > 1)
        self.gcs_heartbeat: Message | None = None  # the ground station's, sent each second of vehicle time
        self._next_gcs_heartbeat_s = -math.inf
        self._rate_anchor: tuple[float, float] | None = None  # (wall, vehicle time) the rate counts from
        self._waits: list[_Wait] = []
        self._source: SetpointSource | None = None
        self._source_period_s = math.inf
        self._next_source_s = -math.inf
        self._watchdog: asyncio.Task[None] | None = None

    @classmethod
    async def open(cls, url: str, *, fleet_origin: GeoPoint, expected_system_id: int | None = None,
                   silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S,
                   packet_tap: PacketTap | None = None, gcs_system_id: int = GCS_SYSTEM_ID,
                   signing: SigningConfig | None = None) -> Vehicle:
        """A vehicle with its link open (GCS ids ``gcs_system_id``/MAV_COMP_ID_MISSIONPLANNER, signed
        with ``signing`` if given), not yet bound."""
        vehicle = cls(url, fleet_origin=fleet_origin, expected_system_id=expected_system_id,
                      silence_timeout_s=silence_timeout_s)
        vehicle.link = await open_link(url, source_system=gcs_system_id, source_component=GCS_COMPONENT_ID,
                                       on_message=vehicle._on_message, packet_tap=packet_tap, signing=signing)
        return vehicle

    def __repr__(self) -> str:
        return f"<Vehicle {self.name}>"

    @property
    def name(self) -> str:
        """``URL (system N)`` once bound, else the URL."""
        return self.url if self.system_id is None else f"{self.url} (system {self.system_id})"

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

    # ----- binding -----
    def accepts_heartbeat(self, msg: Message) -> bool:
        """Whether ``msg`` is the HEARTBEAT of the autopilot this vehicle should bind to."""
        if not is_autopilot_heartbeat(msg):
            return False
        return self.expected_system_id is None or msg.get_srcSystem() == self.expected_system_id

    def bind(self, heartbeat: Message) -> None:
        """Follow the autopilot that sent ``heartbeat`` from now on."""
        self.system_id = heartbeat.get_srcSystem()
        self.component_id = heartbeat.get_srcComponent()
        self.autopilot = heartbeat.autopilot
        self.mav_type = heartbeat.type
        if (self.link is not None and self.link.mav.signing.secret_key is None
                and heartbeat.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED):
            logger.warning("%s signs its packets (MAVLink 2 signing) and will ignore our unsigned commands; "
                           "give the ground station its key (--signing-key)", self.name)
        self._on_heartbeat(heartbeat)
        self._watchdog = asyncio.get_running_loop().create_task(self._watch_silence())

    # ----- receiving -----
    def receive(self, msg: Message) -> None:
        """Take ``msg`` as if it had arrived on the link (a replayed log feeds a vehicle so)."""
        self._on_message(msg)

    def _on_message(self, msg: Message) -> None:
        kind = msg.get_type()
        if self.system_id is None:
            if kind == "HEARTBEAT" and is_autopilot_heartbeat(msg):
                self.heard_system_ids.add(msg.get_srcSystem())
            elif kind == "HEARTBEAT":
                self.heard_others[(msg.get_srcSystem(), msg.get_srcComponent())] = msg.type
            return
        if msg.get_srcSystem() != self.system_id:
            return
        self._last_rx_wall_s = time.monotonic()
        if kind == "STATUSTEXT":  # any component of the vehicle may explain a refusal
            self.statustexts.append(StatusText(msg.severity, msg.text))
            self.statustext_count += 1
        elif msg.get_srcComponent() != self.component_id:
            return
        handler = self._HANDLERS.get(kind)
        if handler is not None:
            handler(self, msg)
        if self._waits:
            self._check_waits()
        if self.on_update is not None:
            self.on_update(self)

    def _clock(self, time_boot_ms: int) -> float:
        t = time_boot_ms * 1e-3
        if self.time_s is None or t > self.time_s:
            self.time_s = t
            self._clock_wall_s = wall = self._last_rx_wall_s
            if self.gcs_heartbeat is not None and not 0.0 <= self._next_gcs_heartbeat_s - t <= GCS_HEARTBEAT_INTERVAL_S:
                # Due (or the clock went back: the vehicle rebooted): one per second of its time.
                self._next_gcs_heartbeat_s = t + GCS_HEARTBEAT_INTERVAL_S
                self.send(self.gcs_heartbeat)
            anchor = self._rate_anchor
            if anchor is None:
                self._rate_anchor = (wall, t)
            elif wall - anchor[0] >= CLOCK_RATE_WINDOW_S:
                self.clock_rate = (t - anchor[1]) / (wall - anchor[0])
                self._rate_anchor = (wall, t)
        return t

    def wall_timeout_s(self, vehicle_s: float) -> float:
        """Wall seconds in which ``vehicle_s`` of this vehicle's time pass (a sped-up SITL runs faster),
        at least :data:`MIN_WALL_TIMEOUT_S`; for timeouts the link counts in wall time (command ACKs)."""
        return max(vehicle_s / max(self.clock_rate, 1.0), MIN_WALL_TIMEOUT_S)

    def _on_heartbeat(self, msg: Message) -> None:
        # HEARTBEAT carries no timestamp: it is dated by the newest vehicle time seen so far.
        self.heartbeat_time_s = self.time_s
        self.base_mode = msg.base_mode
        self.custom_mode = msg.custom_mode
        self.system_status = msg.system_status
        if self.guard is not None and self.released is None:
            problem = self.guard(self)
            if problem is not None:
                self.release(problem)

    def _on_gps_raw(self, msg: Message) -> None:
        self.gps_fix_type = msg.fix_type
        self.satellites_visible = msg.satellites_visible if msg.satellites_visible != 255 else None

    def _reject(self, msg: Message, why: str) -> None:
        """Ignore one impossible message (the state keeps what it had) and count it; the first one is logged."""
        self.rejected_messages += 1
        log = logger.warning if self.rejected_messages == 1 else logger.debug
        log("%s: ignoring %s: %s (all such are counted in rejected_messages)", self.name, msg.get_type(), why)

    def _on_local_position(self, msg: Message) -> None:
        if not _finite(msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz):
            self._reject(msg, "position or velocity not finite")
            return
        t = self._clock(msg.time_boot_ms)
        self.local_position = LocalPosition(time_s=t, pos_ned_m=np.array([msg.x, msg.y, msg.z]),
                                            vel_ned_mps=np.array([msg.vx, msg.vy, msg.vz]))
        self.position_updates += 1
        period = self._source_period_s
        if self._source is not None and t >= self._next_source_s - 0.001 * period and self.origin_enu_m is not None:
            # Stream at the source's period of vehicle time, so a sped-up fleet sees the same rate. Keep
            # to the schedule rather than one period after the last send: on telemetry that comes at
            # uneven intervals (a 40 Hz stream from a 50 Hz loop) that would lower the rate.
            behind = t - self._next_source_s
            self._next_source_s = self._next_source_s + period if behind < period else t + period
            self.send_setpoint(*self._source(t))

    def _on_global_position(self, msg: Message) -> None:
        if _geo_point(msg.lat, msg.lon, msg.alt) is None:
            self._reject(msg, "position off the globe")
            return
        self.global_position = GlobalPosition(time_s=self._clock(msg.time_boot_ms), lat_deg=deg_from_e7(msg.lat),
                                              lon_deg=deg_from_e7(msg.lon), alt_m=msg.alt * 1e-3,
                                              relative_alt_m=msg.relative_alt * 1e-3)

    def _on_attitude(self, msg: Message) -> None:
        if not _finite(msg.roll, msg.pitch):
            self._reject(msg, "attitude not finite")
            return
        self._clock(msg.time_boot_ms)
        self.tilt_rad = math.acos(max(-1.0, min(1.0, math.cos(msg.roll) * math.cos(msg.pitch))))

    def _on_gps_origin(self, msg: Message) -> None:
        origin = _geo_point(msg.latitude, msg.longitude, msg.altitude)
        if origin is None:
            self._reject(msg, "origin off the globe")
            return
        self.gps_origin = origin
        self._place_origin()

    def _on_home(self, msg: Message) -> None:
        home = _geo_point(msg.latitude, msg.longitude, msg.altitude)
        if home is None or not _finite(msg.x, msg.y, msg.z):
            self._reject(msg, "home off the globe or its local position not finite")
            return
        self.home = home
        self.home_local_ned_m = np.array([msg.x, msg.y, msg.z])
        self._place_origin()

    def _on_extended_sys_state(self, msg: Message) -> None:
        self.landed_state = msg.landed_state

    def _on_sys_status(self, msg: Message) -> None:
        self.battery_remaining_pct = msg.battery_remaining if msg.battery_remaining >= 0 else None
        self.battery_voltage_v = msg.voltage_battery * 1e-3 if msg.voltage_battery != 0xFFFF else None

    _HANDLERS: dict[str, Callable[[Vehicle, Message], None]] = {
        "HEARTBEAT": _on_heartbeat, "LOCAL_POSITION_NED": _on_local_position,
        "GLOBAL_POSITION_INT": _on_global_position, "ATTITUDE": _on_attitude,
        "GPS_GLOBAL_ORIGIN": _on_gps_origin, "HOME_POSITION": _on_home,
        "EXTENDED_SYS_STATE": _on_extended_sys_state, "SYS_STATUS": _on_sys_status, "GPS_RAW_INT": _on_gps_raw,
    }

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

    # ----- waiting -----
    def when(self, condition: Condition, *, timeout_s: float, what: str,
             problem: Problem | None = None) -> asyncio.Future[None]:
        """A future that completes once ``condition(self)`` holds; registered (and checked) now.

        Args:
            condition: the state to wait for.
            timeout_s: limit in vehicle time (wall time until the vehicle's clock is known);
                ``math.inf`` waits as long as the vehicle talks.
            what: names the state in the error, e.g. "mode OFFBOARD".
            problem: called on every update; a returned message fails the wait with
                :class:`VehicleFailed` (e.g. "disarmed").

        The future fails with :class:`VehicleTimeout`, :class:`VehicleFailed`, or
        :class:`TelemetryLost` when the vehicle is silent for ``silence_timeout_s``.
        """
        loop = asyncio.get_running_loop()
        future: asyncio.Future[None] = loop.create_future()
        if condition(self):
            future.set_result(None)
            return future
        deadline = math.inf
        if math.isfinite(timeout_s):
            if self.time_s is not None:
                deadline = self.time_s + timeout_s
            else:
                timer = loop.call_later(timeout_s, self._expire, future, what, timeout_s, "s")
                future.add_done_callback(lambda _f: timer.cancel())
        wait = _Wait(condition, problem, future, deadline, what, timeout_s)
        self._waits.append(wait)
        future.add_done_callback(lambda _f: self._waits.remove(wait) if wait in self._waits else None)
        return future

    def _expire(self, future: asyncio.Future[None], what: str, timeout_s: float, unit: str) -> None:
        if not future.done():
            future.set_exception(VehicleTimeout(f"{self.name}: {what} not reached within {timeout_s:g} {unit}"
                                                f"{self.status_hint()}"))

    def _check_waits(self) -> None:
        for wait in tuple(self._waits):
            future = wait.future
            if future.done():
                continue
            if wait.condition(self):
                future.set_result(None)
                continue
            problem = wait.problem(self) if wait.problem is not None else None
            if problem is not None:
                future.set_exception(VehicleFailed(f"{self.name}: {problem} while waiting for {wait.what}"
                                                   f"{self.status_hint()}"))
            elif self.time_s is not None and self.time_s >= wait.deadline_s:
                self._expire(future, wait.what, wait.timeout_s, "s of vehicle time")

    def status_hint(self, since: int | None = None) -> str:
        """``; vehicle says: '<text>'; '<text>'``: the STATUSTEXTs after the ``since``-th (count of
        ``statustext_count``), or the latest one; nothing if there is none."""
        if since is None:
            texts = [self.last_statustext] if self.last_statustext is not None else []
        else:
            texts = list(self.statustexts)[max(0, len(self.statustexts) - (self.statustext_count - since)):]
        return f"; vehicle says: {'; '.join(repr(t.text) for t in texts)}" if texts else ""

    async def _watch_silence(self) -> None:
        while True:
            await asyncio.sleep(_WATCHDOG_PERIOD_S)
            if not self._waits:
                continue
            now = time.monotonic()
            if now - self._last_rx_wall_s >= self.silence_timeout_s:
                error = TelemetryLost(f"{self.name}: no telemetry for {now - self._last_rx_wall_s:.0f} s")
            elif now - self._clock_wall_s >= self.silence_timeout_s:
                error = TelemetryLost(f"{self.name}: its clock stopped: no time-stamped telemetry for "
                                      f"{now - self._clock_wall_s:.0f} s")
            else:
                continue
            for wait in tuple(self._waits):
                if not wait.future.done():
                    wait.future.set_exception(error)

    def release(self, reason: str) -> None:
        """Stop sending setpoints to this vehicle for good (the pilot or a failsafe has it); logged."""
        self.released = reason
        self.stream_setpoints(None)
        logger.warning("%s: %s; no more setpoints to it, it is left to the pilot and its autopilot",
                       self.name, reason)

    # ----- sending -----
    def send(self, msg: Message) -> None:
        """Send ``msg`` on this vehicle's link."""
        assert self.link is not None
        self.link.send(msg)

    def send_setpoint(self, pos_m: np.ndarray, vel_mps: np.ndarray, acc_mps2: np.ndarray) -> None:
        """SET_POSITION_TARGET_LOCAL_NED from a fleet-frame setpoint (position, velocity, acceleration)."""
        if self.origin_enu_m is None:
            raise VehicleError(f"{self.name}: no local origin yet, cannot place a setpoint")
        self.send_local_setpoint(enu_to_ned(np.stack((np.asarray(pos_m, dtype=float) - self.origin_enu_m,
                                                      vel_mps, acc_mps2))))

    def send_local_setpoint(self, setpoint_ned: np.ndarray | Sequence[Sequence[float]]) -> None:
        """SET_POSITION_TARGET_LOCAL_NED of rows (position m, velocity m/s, acceleration m/s²) in local NED,
        a (3, 3) array or three rows of Python floats."""
        rows = setpoint_ned.tolist() if isinstance(setpoint_ned, np.ndarray) else setpoint_ned
        (n, e, d), (vn, ve, vd), (an, ae, ad) = rows
        time_boot_ms = int(round((self.time_s or 0.0) * 1000)) & 0xFFFFFFFF
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(
            time_boot_ms, self.system_id, self.component_id, SETPOINT_FRAME, SETPOINT_TYPE_MASK,
            n, e, d, vn, ve, vd, an, ae, ad, 0.0, 0.0))
        self.setpoints_sent += 1
        self._note_setpoint_gap()

    def _note_setpoint_gap(self) -> None:
        """Track the longest vehicle-time gap between setpoints; warn when it nears, then passes, the timeout."""
        t, last = self.time_s, self._last_setpoint_s
        self._last_setpoint_s = t
        timeout = self.setpoint_timeout_s
        if t is None or last is None or t - last <= self.longest_setpoint_gap_s:
            return
        previous, gap = self.longest_setpoint_gap_s, t - last
        self.longest_setpoint_gap_s = gap
        if timeout is None:
            return
        for limit, outcome in ((timeout, "beyond"), (SETPOINT_GAP_WARNING_FRACTION * timeout, "close to")):
            if previous <= limit < gap:
                logger.warning("%s: %.2f s of vehicle time between two setpoints, %s its %g s setpoint timeout: "
                               "the ground station is not keeping up", self.name, gap, outcome, timeout)
                break

    def stream_setpoints(self, source: SetpointSource | None, *, rate_hz: float = 20.0) -> None:
        """Send ``source(vehicle time)`` every 1/rate_hz s of vehicle time, or stop (None).

        Sending is driven by the vehicle's own LOCAL_POSITION_NED, so it keeps pace with a
        sped-up simulation.
        """
        self._source = source
        self._source_period_s = 1.0 / rate_hz
        self._next_source_s = -math.inf

    async def aclose(self) -> None:
        """Stop the watchdog and close the link."""
        if self._watchdog is not None:
            self._watchdog.cancel()
        if self.link is not None:
            await self.link.aclose()


class Fleet:
    """The vehicles of one flight, one link each, in scenario order.

    Use :meth:`connect`, as an async context manager::

        async with await Fleet.connect(urls, fleet_origin=origin) as fleet:
            ...
    """

    def __init__(self, vehicles: Sequence[Vehicle]) -> None:
        self.vehicles = list(vehicles)
        self.by_key: dict[tuple[int, int], Vehicle] = {}
        self._heartbeat_task: asyncio.Task[None] | None = None

    def __len__(self) -> int:
        return len(self.vehicles)

    def __iter__(self):
        return iter(self.vehicles)

    def __getitem__(self, index: int) -> Vehicle:
        return self.vehicles[index]

    @classmethod
    async def connect(cls, urls: Sequence[str], *, fleet_origin: GeoPoint,
                      expected_system_ids: Sequence[int | None] | None = None,
                      heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S,
                      silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S,
                      packet_tap: PacketTap | None = None, gcs_system_id: int = GCS_SYSTEM_ID,
                      signing_key: bytes | None = None) -> Fleet:
        """Open every link, announce the GCS (as ``gcs_system_id``), and bind each link to its autopilot.

        ``packet_tap`` sees every frame of every link (see :mod:`protocol.link`). ``signing_key``
        (32 bytes) signs every link, link ``i`` with link id ``i mod 256`` (see the module docstring).

        Raises:
            NoHeartbeat: a link heard no (matching) autopilot within ``heartbeat_timeout_s``.
            DuplicateSystemId: two links reach the same system id, or an autopilot uses ``gcs_system_id``.
            ValueError: a bad connection string; LinkOpenError: a link cannot be opened.
        """
        expected = list(expected_system_ids) if expected_system_ids is not None else [None] * len(urls)
        if len(expected) != len(urls):
            raise ValueError(f"{len(urls)} links but {len(expected)} expected system ids")
        fleet = cls([])
        try:
            for i, (url, sysid) in enumerate(zip(urls, expected)):
                signing = None if signing_key is None else SigningConfig(key=signing_key, link_id=i % 256)
                fleet.vehicles.append(await Vehicle.open(url, fleet_origin=fleet_origin, expected_system_id=sysid,
                                                         silence_timeout_s=silence_timeout_s,
                                                         packet_tap=packet_tap, gcs_system_id=gcs_system_id,
                                                         signing=signing))
            await fleet._bind_all(heartbeat_timeout_s)
        except BaseException:
            await fleet.aclose()
            raise
        return fleet

    async def _bind_all(self, timeout_s: float) -> None:
        waits = []
        for vehicle in self.vehicles:
            assert vehicle.link is not None
            waits.append(vehicle.link.wait_for(vehicle.accepts_heartbeat, timeout_s))
        self._heartbeat_task = asyncio.get_running_loop().create_task(self._send_heartbeats())
        results = await asyncio.gather(*waits, return_exceptions=True)
        missing = []
        for vehicle, result in zip(self.vehicles, results):
            if isinstance(result, LinkTimeout):
                missing.append(_no_heartbeat(vehicle, timeout_s))
            elif isinstance(result, BaseException):
                raise result
        if missing:
            raise NoHeartbeat("; ".join(missing))
        seen: dict[int, Vehicle] = {}
        for vehicle, heartbeat in zip(self.vehicles, results):
            sysid = heartbeat.get_srcSystem()
            assert vehicle.link is not None
            if sysid == vehicle.link.source_system:
                raise DuplicateSystemId(f"the autopilot on {vehicle.url} has system id {sysid}, the ground "
                                        f"station's own; give the GCS another one (--gcs-sysid)")
            if sysid in seen:
                raise DuplicateSystemId(f"system id {sysid} answers on both {seen[sysid].url} and {vehicle.url}; "
                                        f"give every vehicle its own system id")
            seen[sysid] = vehicle
            vehicle.bind(heartbeat)
            self.by_key[(sysid, heartbeat.get_srcComponent())] = vehicle

    async def _send_heartbeats(self) -> None:
        # 1 Hz of each vehicle's own clock (time_boot_ms): an autopilot times its GCS failsafe
        # (ArduCopter FS_GCS_TIMEOUT) on that clock, so a fleet simulated 20x faster must still hear
        # one every vehicle second, not every 20. Each vehicle sends its own as its clock advances
        # (Vehicle._clock); this task covers, at 1 Hz of wall time, a vehicle whose clock is not
        # known yet or has not advanced for a second (silent, or not time-stamping).
        heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      mavlink.MAV_STATE_ACTIVE, 3)
        for vehicle in self.vehicles:
            vehicle.gcs_heartbeat = heartbeat
        while True:
            now = time.monotonic()
            for vehicle in self.vehicles:
                if vehicle.time_s is None or now - vehicle._clock_wall_s >= GCS_HEARTBEAT_INTERVAL_S:
                    vehicle.send(heartbeat)
            await asyncio.sleep(GCS_HEARTBEAT_INTERVAL_S)

    async def when(self, condition: Callable[[Vehicle | None], bool], *, what: str,
                   give_up_at: Callable[[], float | None] | None = None) -> None:
        """Wait until ``condition(vehicle)`` holds, checked (first with None) and then after every
        message of any vehicle, with the vehicle that sent it. ``give_up_at`` is asked after each
        check that fails, until it names a time on the event loop's clock: the wait ends then,
        whether the condition holds or not.

        Raises:
            TelemetryLost: no vehicle at all sent anything for ``silence_timeout_s`` wall seconds.
        """
        if condition(None):
            return
        loop = asyncio.get_running_loop()
        future: asyncio.Future[None] = loop.create_future()
        timer: asyncio.TimerHandle | None = None

        def end() -> None:
            if not future.done():
                future.set_result(None)

        def arm_timer() -> None:
            nonlocal timer
            if timer is None and give_up_at is not None and (at := give_up_at()) is not None:
                timer = loop.call_at(at, end)

        def check(vehicle: Vehicle) -> None:
            if future.done():
                return
            if condition(vehicle):
                future.set_result(None)
            else:
                arm_timer()

        arm_timer()
        for vehicle in self.vehicles:
            vehicle.on_update = check
        silence_s = min(v.silence_timeout_s for v in self.vehicles)
        try:
            # asyncio.wait, not wait_for: Python 3.11's wait_for drops a cancellation (SIGINT's) that
            # arrives in the loop pass the future completes in, and this wait runs every tick.
            while not (await asyncio.wait((future,), timeout=_WATCHDOG_PERIOD_S))[0]:
                quiet_s = time.monotonic() - max(v._last_rx_wall_s for v in self.vehicles)
                if quiet_s >= silence_s:
                    raise TelemetryLost(f"no telemetry from any vehicle for {quiet_s:.0f} s while waiting "
                                        f"for {what}")
        finally:
            for vehicle in self.vehicles:
                vehicle.on_update = None
            future.cancel()
            if timer is not None:
                timer.cancel()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Latest measured positions and velocities (N, 3), fleet frame, m and m/s."""
        rows = []
        for vehicle in self.vehicles:
            position = vehicle.local_position
            if position is None or vehicle.origin_enu_m is None:
                raise VehicleError(f"{vehicle.name}: no position in the fleet frame yet")
            rows += (position.pos_ned_m, position.vel_ned_mps, vehicle.origin_enu_m)
        # One array of every vehicle's (position, velocity, origin) rows: three numpy calls, not three per vehicle.
        ned_pos, ned_vel, origin = np.array(rows).reshape(-1, 3, 3).transpose(1, 0, 2)
        return origin + ned_to_enu(ned_pos), ned_to_enu(ned_vel)

    def send_setpoints(self, pos_m: np.ndarray, vel_mps: np.ndarray, acc_mps2: np.ndarray) -> None:
        """Send every vehicle its row of the fleet-frame setpoints (N, 3 each), in its own local frame.

        Released vehicles get nothing.
        """
        origin = np.array([vehicle.origin_enu_m for vehicle in self.vehicles], dtype=float)
        # One conversion for the fleet, to Python floats (what the messages take): this runs between
        # the last position report of a tick and the first setpoint that answers it.
        ned = enu_to_ned(np.stack((pos_m - origin, vel_mps, acc_mps2), axis=1)).tolist()
        for vehicle, rows in zip(self.vehicles, ned):
            if vehicle.released is None:
                vehicle.send_local_setpoint(rows)

    def index_of(self, system_id: int) -> int:
        """Position in the fleet of the vehicle with ``system_id``; VehicleError if there is none."""
        for i, vehicle in enumerate(self.vehicles):
            if vehicle.system_id == system_id:
                return i
        raise VehicleError(f"no vehicle has system id {system_id}; the fleet has "
                           f"{', '.join(str(v.system_id) for v in self.vehicles)}")

    async def aclose(self) -> None:
        """Stop the GCS heartbeat and close every link."""
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
        for vehicle in self.vehicles:
            await vehicle.aclose()

    async def __aenter__(self) -> Fleet:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()


def _finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


def _geo_point(lat_e7: int, lon_e7: int, alt_mm: int) -> GeoPoint | None:
    """The GeoPoint of MAVLink's integer position (degE7, degE7, mm), None if it is off the globe."""
    try:
        return GeoPoint(deg_from_e7(lat_e7), deg_from_e7(lon_e7), alt_mm * 1e-3)
    except ValueError:
        return None


def _no_heartbeat(vehicle: Vehicle, timeout_s: float) -> str:
    message = _missing_autopilot(vehicle, timeout_s)
    hint = _signing_hint(vehicle.link) if vehicle.link is not None else None
    return message if hint is None else f"{message}; {hint}"


def _signing_hint(link: Link) -> str | None:
    """Why a signed link heard nothing: its packets dropped for their signature, if any were."""
    if not link.stats.signing_rejects:
        return None
    signing = link.mav.signing
    # Nothing is accepted unsigned on a GCS link, so every bad signature is also a reject.
    badly_signed = signing.badsig_count
    unsigned = max(0, signing.reject_count - badly_signed)
    if not unsigned:
        return f"dropped {badly_signed} packets signed with another key: is --signing-key the vehicle's?"
    if not badly_signed:
        return f"dropped {unsigned} unsigned packets: does the vehicle sign (sitl-fleet --signing-key)?"
    return f"dropped {badly_signed} packets signed with another key and {unsigned} unsigned: check --signing-key"


def _missing_autopilot(vehicle: Vehicle, timeout_s: float) -> str:
    others = sorted(vehicle.heard_system_ids - {vehicle.expected_system_id})
    if vehicle.expected_system_id is not None and others:
        return (f"no heartbeat from autopilot system {vehicle.expected_system_id} on {vehicle.url} after "
                f"{timeout_s:g} s (heard system {', '.join(map(str, others))} instead)")
    if vehicle.heard_others:
        heard = ", ".join(f"{_type_name(mav_type)} (system {system}, component {component})"
                          for (system, component), mav_type in sorted(vehicle.heard_others.items()))
        return f"no autopilot on {vehicle.url}: only heard {heard} within {timeout_s:g} s"
    return f"no autopilot heartbeat on {vehicle.url} after {timeout_s:g} s"


def _type_name(mav_type: int) -> str:
    entry = mavlink.enums["MAV_TYPE"].get(mav_type)
    return entry.name if entry is not None else f"MAV_TYPE({mav_type})"
