"""One format for everything tracked from MAVLink traffic: targets to follow, traffic to avoid.

Three messages carry another object's position, and both sides of the project read and write
them through this module, so a vehicle's Follow mode and the ground station's live target
decode the same bytes the same way:

- FOLLOW_TARGET, what QGroundControl, phone apps and MAVSDK's follow_me send to ArduPilot's
  Follow mode and PX4's Follow-Me. Its ``est_capabilities`` bits say which fields hold
  estimates (bit 0 position, bit 1 velocity), as both firmwares read them; ``alt`` is AMSL
  (ArduPilot's AP_Follow and PX4's FollowTarget both take it so); ``timestamp`` is the
  sender's clock in ms.
- GLOBAL_POSITION_INT of a system id (another vehicle, a tracker): position degE7, ``alt``
  mm AMSL, velocity cm/s NED, ``time_boot_ms`` the sender's clock.
- ADSB_VEHICLE (manned traffic, forwarded by a vehicle's ADS-B receiver): position degE7,
  ``altitude`` mm (geometric or QNH, both taken as AMSL here), horizontal speed cm/s along
  ``heading`` cdeg and vertical speed cm/s up, each valid only where ``flags`` says so;
  ``tslc`` is the seconds since the receiver last heard the aircraft.

A decoded report keeps the sender's clock and age so that the filter that estimates a
track's motion can place each sample in time; it does not judge jumps (that needs the
track's history) but :func:`report_problem` refuses what no track can be built from.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.dialect import mavlink
from protocol.frames import GeoPoint, deg_e7, deg_from_e7, enu_to_geodetic, enu_to_ned, geodetic_to_enu, ned_to_enu

SOURCE_FOLLOW_TARGET = "follow-target"
"""FOLLOW_TARGET: a target to follow (QGC, phone apps, MAVSDK follow_me)."""
SOURCE_GLOBAL_POSITION = "global-position"
"""GLOBAL_POSITION_INT of one system id: another vehicle or a tracker."""
SOURCE_ADSB = "adsb"
"""ADSB_VEHICLE: manned traffic heard by an ADS-B receiver."""
SOURCES = (SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION, SOURCE_ADSB)

FOLLOW_TARGET_POSITION = 1 << 0
"""FOLLOW_TARGET.est_capabilities bit: lat, lon and alt hold an estimate."""
FOLLOW_TARGET_VELOCITY = 1 << 1
"""FOLLOW_TARGET.est_capabilities bit: vel holds an estimate."""

MAX_ALTITUDE_AMSL_M = 50_000.0
"""Higher (or deeper than minus this) is no aircraft's altitude: a corrupt report."""
_UNKNOWN_HEADING_CDEG = 65535
_ADSB_VELOCITY_FLAGS = mavlink.ADSB_FLAGS_VALID_HEADING | mavlink.ADSB_FLAGS_VALID_VELOCITY
_CALLSIGN_BYTES = 9


@dataclass(frozen=True, kw_only=True)
class TrackReport:
    """One report of a tracked object, as its message carried it.

    Attributes:
        source: one of :data:`SOURCES`.
        ident: the sender's system id (follow-target, global-position) or the ICAO address (adsb).
        lat_deg, lon_deg: WGS-84, degrees.
        alt_amsl_m: altitude above mean sea level, m.
        vel_ned_mps: velocity (north, east, down), m/s; None when the message carries no valid one.
        sample_time_s: the sender's clock at the sample (FOLLOW_TARGET.timestamp,
            GLOBAL_POSITION_INT.time_boot_ms), s; None for ADSB, which has none.
        age_s: ADSB ``tslc``, the seconds since the receiver last heard the aircraft; 0 otherwise.
        callsign: ADSB callsign, "" otherwise.
        invalid: why the message itself says its position is not to be used ("" when it is).
    """

    source: str
    ident: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_mps: tuple[float, float, float] | None
    sample_time_s: float | None
    age_s: float = 0.0
    callsign: str = ""
    invalid: str = ""

    @classmethod
    def from_enu(cls, *, source: str, ident: int, pos_enu_m: np.ndarray, vel_enu_mps: np.ndarray | None,
                 origin: GeoPoint, sample_time_s: float | None = None, age_s: float = 0.0,
                 callsign: str = "") -> TrackReport:
        """The report of an object at ``pos_enu_m`` (m, fleet ENU about ``origin``), moving at ``vel_enu_mps``."""
        lat, lon, alt = enu_to_geodetic(np.asarray(pos_enu_m, float), origin)
        vel = None if vel_enu_mps is None else tuple(float(v) for v in enu_to_ned(np.asarray(vel_enu_mps, float)))
        return cls(source=source, ident=ident, lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=float(alt),
                   vel_ned_mps=vel, sample_time_s=sample_time_s, age_s=age_s, callsign=callsign)

    def pos_enu_m(self, origin: GeoPoint) -> np.ndarray:
        """The position in the fleet frame about ``origin`` (ENU, m), shape (3,)."""
        return geodetic_to_enu(self.lat_deg, self.lon_deg, self.alt_amsl_m, origin).reshape(3)

    def vel_enu_mps(self) -> np.ndarray | None:
        """The velocity in the fleet frame (ENU, m/s), or None when the report has none."""
        return None if self.vel_ned_mps is None else ned_to_enu(np.array(self.vel_ned_mps))


def _follow_target(msg) -> TrackReport:
    has_position = bool(msg.est_capabilities & FOLLOW_TARGET_POSITION)
    vel = tuple(float(v) for v in msg.vel) if msg.est_capabilities & FOLLOW_TARGET_VELOCITY else None
    return TrackReport(source=SOURCE_FOLLOW_TARGET, ident=msg.get_srcSystem(), lat_deg=deg_from_e7(msg.lat),
                       lon_deg=deg_from_e7(msg.lon), alt_amsl_m=float(msg.alt), vel_ned_mps=vel,
                       sample_time_s=msg.timestamp * 1e-3,
                       invalid="" if has_position else "FOLLOW_TARGET est_capabilities says it has no position")


def _global_position(msg) -> TrackReport:
    return TrackReport(source=SOURCE_GLOBAL_POSITION, ident=msg.get_srcSystem(), lat_deg=deg_from_e7(msg.lat),
                       lon_deg=deg_from_e7(msg.lon), alt_amsl_m=msg.alt * 1e-3,
                       vel_ned_mps=(msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2),
                       sample_time_s=msg.time_boot_ms * 1e-3)


def _adsb_vehicle(msg) -> TrackReport:
    vel = None
    if msg.flags & _ADSB_VELOCITY_FLAGS == _ADSB_VELOCITY_FLAGS:
        course_rad = math.radians(msg.heading * 1e-2)
        speed_mps = msg.hor_velocity * 1e-2
        climb_mps = msg.ver_velocity * 1e-2 if msg.flags & mavlink.ADSB_FLAGS_VERTICAL_VELOCITY_VALID else 0.0
        vel = (speed_mps * math.cos(course_rad), speed_mps * math.sin(course_rad), -climb_mps)
    invalid = ""
    if not msg.flags & mavlink.ADSB_FLAGS_VALID_COORDS:
        invalid = "ADSB_VEHICLE flags say its coordinates are not valid"
    elif not msg.flags & mavlink.ADSB_FLAGS_VALID_ALTITUDE:
        invalid = "ADSB_VEHICLE flags say its altitude is not valid"
    callsign = msg.callsign if isinstance(msg.callsign, str) else msg.callsign.decode("ascii", "replace")
    return TrackReport(source=SOURCE_ADSB, ident=msg.ICAO_address, lat_deg=deg_from_e7(msg.lat),
                       lon_deg=deg_from_e7(msg.lon), alt_amsl_m=msg.altitude * 1e-3, vel_ned_mps=vel,
                       sample_time_s=None, age_s=float(msg.tslc), callsign=callsign.rstrip("\x00 "),
                       invalid=invalid)


_DECODERS = {"FOLLOW_TARGET": _follow_target, "GLOBAL_POSITION_INT": _global_position,
             "ADSB_VEHICLE": _adsb_vehicle}


def report_from_message(msg) -> TrackReport | None:
    """The report a pymavlink message carries, or None when it is not one of the three track messages."""
    decode = _DECODERS.get(msg.get_type())
    return None if decode is None else decode(msg)


def report_problem(report: TrackReport) -> str | None:
    """Why no track may use ``report`` (one line), or None when it is usable.

    Refused: what the message itself marks invalid, a latitude or longitude that is not a
    number or beyond ±90° / ±180°, an altitude beyond ±50 km, a velocity that is not finite.
    """
    if report.invalid:
        return report.invalid
    for name, value, limit in (("latitude", report.lat_deg, 90.0), ("longitude", report.lon_deg, 180.0),
                               ("altitude", report.alt_amsl_m, MAX_ALTITUDE_AMSL_M)):
        if not math.isfinite(value) or abs(value) > limit:
            unit = "m AMSL" if name == "altitude" else "deg"
            return f"{report.source} {report.ident}: {name} {value!r} {unit} is not within ±{limit:g}"
    if report.vel_ned_mps is not None and not all(math.isfinite(v) for v in report.vel_ned_mps):
        return f"{report.source} {report.ident}: velocity {report.vel_ned_mps!r} m/s is not finite"
    return None


def follow_target_message(mav: mavlink.MAVLink, report: TrackReport, *, timestamp_ms: int):
    """FOLLOW_TARGET for ``report``, stamped with the sender's clock ``timestamp_ms``."""
    capabilities = FOLLOW_TARGET_POSITION
    vel = (0.0, 0.0, 0.0)
    if report.vel_ned_mps is not None:
        capabilities |= FOLLOW_TARGET_VELOCITY
        vel = report.vel_ned_mps
    return mav.follow_target_encode(timestamp_ms, capabilities, deg_e7(report.lat_deg), deg_e7(report.lon_deg),
                                    report.alt_amsl_m, vel, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                                    (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)


def _course_cdeg(vel_ned_mps: tuple[float, float, float]) -> int:
    return round(math.degrees(math.atan2(vel_ned_mps[1], vel_ned_mps[0])) % 360.0 * 100) % 36000


def adsb_vehicle_message(mav: mavlink.MAVLink, report: TrackReport):
    """ADSB_VEHICLE for ``report`` (geometric altitude, a simulated light aircraft), its flags set for what it holds."""
    flags = (mavlink.ADSB_FLAGS_VALID_COORDS | mavlink.ADSB_FLAGS_VALID_ALTITUDE | mavlink.ADSB_FLAGS_SIMULATED)
    heading, speed_cms, climb_cms = 0, 0, 0
    if report.vel_ned_mps is not None:
        flags |= _ADSB_VELOCITY_FLAGS | mavlink.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
        north, east, down = report.vel_ned_mps
        heading = _course_cdeg(report.vel_ned_mps)
        speed_cms = min(round(math.hypot(north, east) * 100), 65535)
        climb_cms = max(-32768, min(round(-down * 100), 32767))
    if report.callsign:
        flags |= mavlink.ADSB_FLAGS_VALID_CALLSIGN
    callsign = report.callsign.encode("ascii", "replace")[:_CALLSIGN_BYTES - 1]
    return mav.adsb_vehicle_encode(report.ident, deg_e7(report.lat_deg), deg_e7(report.lon_deg),
                                   mavlink.ADSB_ALTITUDE_TYPE_GEOMETRIC, round(report.alt_amsl_m * 1e3), heading,
                                   speed_cms, climb_cms, callsign, mavlink.ADSB_EMITTER_TYPE_LIGHT,
                                   max(0, min(round(report.age_s), 255)), flags, 0)


def global_position_int_message(mav: mavlink.MAVLink, report: TrackReport, *, time_boot_ms: int,
                                relative_alt_m: float):
    """GLOBAL_POSITION_INT for ``report`` at the sender's ``time_boot_ms``; ``relative_alt_m`` above its home."""
    vel = report.vel_ned_mps or (0.0, 0.0, 0.0)
    heading = _UNKNOWN_HEADING_CDEG if report.vel_ned_mps is None or math.hypot(vel[0], vel[1]) == 0.0 \
        else _course_cdeg(report.vel_ned_mps)
    return mav.global_position_int_encode(time_boot_ms, deg_e7(report.lat_deg), deg_e7(report.lon_deg),
                                          round(report.alt_amsl_m * 1e3), round(relative_alt_m * 1e3),
                                          *(max(-32768, min(round(v * 100), 32767)) for v in vel), heading)
