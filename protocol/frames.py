"""Frames at the MAVLink boundary: the paper's ENU world frame, MAVLink's NED, WGS-84.

The math frame is the paper's: x east, y north, z up, metres (ENU). MAVLink local frames
(LOCAL_POSITION_NED, SET_POSITION_TARGET_LOCAL_NED) are x north, y east, z down (NED).
Converting swaps x and y and negates z, the same for positions, velocities and
accelerations. Headings: ENU yaw is measured from +x (east) counter-clockwise, NED yaw
from north clockwise; both are wrapped to [-pi, pi), and yaw rates change sign. Attitude:
the paper's Euler angles (φ about east, θ about north, ψ from east, counter-clockwise) and
body rates (p, q, r) become MAVLink's roll = φ, pitch = −θ, yaw = π/2 − ψ and rates
(p, −q, −r). Latitudes and longitudes ride in MAVLink as degrees × 1e7 (degE7).

Every conversion has an array form (numpy, any leading shape, for a fleet's arrays) and,
where one message's handling needs it, a float form (``ned_to_enu_xyz``, ``*_float``): a numpy call
on a 3-vector costs more than the rest of a setpoint's handling.

Geodetic <-> local tangent plane goes exactly through ECEF on the WGS-84 ellipsoid. The
altitudes of a point and of its origin must share one datum (both AMSL or both ellipsoidal);
the conversion treats them as heights above the ellipsoid.

Also here: the POSITION_TARGET_TYPEMASK bits of SET_POSITION_TARGET_* as an IntFlag, and
builders so that no magic type_mask integers appear elsewhere.
"""
from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.dialect import mavlink

WGS84_A_M = 6378137.0
"""WGS-84 semi-major axis."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening."""
_E2 = WGS84_F * (2.0 - WGS84_F)
_B_M = WGS84_A_M * (1.0 - WGS84_F)
_EP2 = _E2 / (1.0 - _E2)

FloatArray = NDArray[np.float64]


def _as_vectors(v: ArrayLike) -> FloatArray:
    array = np.asarray(v, dtype=np.float64)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"expected an array of shape (..., 3), got shape {array.shape}")
    return array


_SWAP_XY = np.array([1, 0, 2])
_FLIP_Z = np.array([1.0, 1.0, -1.0])


def enu_to_ned(v: ArrayLike) -> FloatArray:
    """ENU vectors (..., 3) to NED: (e, n, u) -> (n, e, -u). Returns a new array."""
    return _as_vectors(v).take(_SWAP_XY, axis=-1) * _FLIP_Z


def ned_to_enu(v: ArrayLike) -> FloatArray:
    """NED vectors (..., 3) to ENU: (n, e, d) -> (e, n, -d). Returns a new array."""
    return enu_to_ned(v)  # the swap is its own inverse


def ned_to_enu_xyz(x: float, y: float, z: float) -> tuple[float, float, float]:
    """One NED vector as floats to ENU: (n, e, d) -> (e, n, -d)."""
    return y, x, -z


@functools.lru_cache(maxsize=16)
def ned_gather(starts: tuple[int, ...]) -> tuple[NDArray[np.intp], FloatArray]:
    """(columns, signs) such that ``rows[:, columns] * signs`` is :func:`enu_columns_to_ned` of
    ``rows``: for a hot path that applies the same gather on every call (read-only arrays)."""
    columns = np.concatenate([start + _SWAP_XY for start in starts])
    signs = np.tile(_FLIP_Z, len(starts))
    columns.setflags(write=False)
    signs.setflags(write=False)
    return columns, signs


def enu_columns_to_ned(rows: FloatArray, starts: tuple[int, ...]) -> FloatArray:
    """The ENU 3-vectors at columns ``start:start + 3`` of ``rows`` (N, k), for each of ``starts``,
    converted to NED side by side: (N, 3 * len(starts)).

    One gather and one multiply for the whole fleet (a fleet's positions and velocities for
    LOCAL_POSITION_NED are ``starts=(0, 6)`` of its model states).
    """
    columns, signs = ned_gather(starts)
    return rows[:, columns] * signs


def wrap_pi(angle_rad: ArrayLike) -> FloatArray:
    """Angles wrapped to [-pi, pi), rad."""
    return np.mod(np.asarray(angle_rad, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi


def yaw_enu_to_ned(yaw_enu_rad: ArrayLike) -> FloatArray:
    """ENU heading (from east, counter-clockwise) to NED yaw (from north, clockwise)."""
    return wrap_pi(np.pi / 2.0 - np.asarray(yaw_enu_rad, dtype=np.float64))


def yaw_ned_to_enu(yaw_ned_rad: ArrayLike) -> FloatArray:
    """NED yaw (from north, clockwise) to ENU heading (from east, counter-clockwise)."""
    return yaw_enu_to_ned(yaw_ned_rad)  # the reflection about 45 degrees is its own inverse


def yaw_enu_to_ned_float(yaw_enu_rad: float) -> float:
    """:func:`yaw_enu_to_ned` of one float (NaN for a non-finite yaw)."""
    return (math.pi / 2.0 - yaw_enu_rad + math.pi) % (2.0 * math.pi) - math.pi


def yaw_ned_to_enu_float(yaw_ned_rad: float) -> float:
    """:func:`yaw_ned_to_enu` of one float."""
    return yaw_enu_to_ned_float(yaw_ned_rad)  # the reflection is its own inverse


def yaw_rate_enu_to_ned(yaw_rate_enu_radps: float) -> float:
    """ENU yaw rate (counter-clockwise seen from above) to NED (clockwise); floats or arrays."""
    return -yaw_rate_enu_radps


def yaw_rate_ned_to_enu(yaw_rate_ned_radps: float) -> float:
    """NED yaw rate (clockwise seen from above) to ENU (counter-clockwise); floats or arrays."""
    return -yaw_rate_ned_radps


def euler_enu_to_ned(euler_rad: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Paper Euler angles (..., 3) to MAVLink ATTITUDE roll, pitch, yaw (NED, yaw from north, CW).

    In the model a positive θ accelerates along the heading (nose down) and a positive φ to
    the right of it, so roll_ned = φ, pitch_ned = −θ, yaw_ned = π/2 − ψ, wrapped to [−π, π).
    One vehicle's angles (3,) give three scalars, a fleet's (N, 3) three (N,) arrays.
    """
    e = np.asarray(euler_rad, dtype=np.float64)
    return e[..., 0], -e[..., 1], yaw_enu_to_ned(e[..., 2])


def body_rates_enu_to_ned(rates_radps: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The model's body rates (p, q, r) (..., 3) to ATTITUDE rollspeed, pitchspeed, yawspeed:
    (p, −q, −r), the signs of :func:`euler_enu_to_ned`'s angles."""
    r = np.asarray(rates_radps, dtype=np.float64)
    return r[..., 0], -r[..., 1], -r[..., 2]


def heading_cdeg(yaw_ned_rad: ArrayLike) -> NDArray[np.int64]:
    """Headings from north, clockwise (rad) to whole centidegrees in [0, 36000), as MAVLink's
    ``hdg`` and ``cog`` fields take them."""
    return np.rint(np.degrees(yaw_ned_rad) * 100).astype(np.int64) % 36000


def course_ned_rad(vel_enu_mps: ArrayLike) -> FloatArray:
    """Course over ground (rad from north, clockwise, in (-pi, pi]) of ENU velocities (..., 3)."""
    v = _as_vectors(vel_enu_mps)
    return np.arctan2(v[..., 0], v[..., 1])


def body_ned_to_local_ned(vectors_frd: ArrayLike, yaw_ned_rad: float) -> FloatArray:
    """Vectors (..., 3) in MAV_FRAME_BODY_NED (forward, right, down, turned by the heading only,
    as PX4 and ArduCopter read it) to local NED, for a vehicle at NED yaw ``yaw_ned_rad``."""
    c, s = math.cos(yaw_ned_rad), math.sin(yaw_ned_rad)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return _as_vectors(vectors_frd) @ turn.T


def deg_e7(angle_deg: float) -> int:
    """Degrees to MAVLink degE7 (rounded, half to even)."""
    return int(round(angle_deg * 1e7))


def deg_e7_array(angle_deg: ArrayLike) -> NDArray[np.int64]:
    """:func:`deg_e7` of an array."""
    return np.rint(np.asarray(angle_deg, dtype=np.float64) * 1e7).astype(np.int64)


def deg_from_e7(angle_e7: float) -> float:
    """MAVLink degE7 to degrees (floats or arrays)."""
    return angle_e7 * 1e-7


@dataclass(frozen=True)
class GeoPoint:
    """A WGS-84 position: latitude and longitude in degrees, altitude in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"latitude {self.lat_deg} deg is outside -90..90")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"longitude {self.lon_deg} deg is outside -180..180")


def _geodetic_to_ecef(lat_rad: FloatArray, lon_rad: FloatArray, alt_m: FloatArray) -> FloatArray:
    sin_lat = np.sin(lat_rad)
    cos_lat = np.cos(lat_rad)
    n = WGS84_A_M / np.sqrt(1.0 - _E2 * sin_lat**2)
    return np.stack(
        [
            (n + alt_m) * cos_lat * np.cos(lon_rad),
            (n + alt_m) * cos_lat * np.sin(lon_rad),
            (n * (1.0 - _E2) + alt_m) * sin_lat,
        ],
        axis=-1,
    )


def _ecef_to_geodetic(ecef_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Heikkinen's closed form (exact, no iteration); returns radians and metres."""
    x, y, z = ecef_m[..., 0], ecef_m[..., 1], ecef_m[..., 2]
    p = np.hypot(x, y)
    f = 54.0 * _B_M**2 * z**2
    g = p**2 + (1.0 - _E2) * z**2 - _E2 * (WGS84_A_M**2 - _B_M**2)
    c = _E2**2 * f * p**2 / g**3
    s = np.cbrt(1.0 + c + np.sqrt(c**2 + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    big_p = f / (3.0 * k**2 * g**2)
    q = np.sqrt(1.0 + 2.0 * _E2**2 * big_p)
    r0 = -(big_p * _E2 * p) / (1.0 + q) + np.sqrt(
        0.5 * WGS84_A_M**2 * (1.0 + 1.0 / q) - big_p * (1.0 - _E2) * z**2 / (q * (1.0 + q)) - 0.5 * big_p * p**2
    )
    u = np.hypot(p - _E2 * r0, z)
    v = np.sqrt((p - _E2 * r0) ** 2 + (1.0 - _E2) * z**2)
    z0 = _B_M**2 * z / (WGS84_A_M * v)
    alt_m = u * (1.0 - _B_M**2 / (WGS84_A_M * v))
    return np.arctan2(z + _EP2 * z0, p), np.arctan2(y, x), alt_m


def _enu_rotation(origin: GeoPoint) -> FloatArray:
    """Rows are the east, north and up unit vectors of ``origin`` in ECEF."""
    lat, lon = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def _origin_ecef(origin: GeoPoint) -> FloatArray:
    lat, lon, alt = (np.asarray(x, dtype=np.float64) for x in (origin.lat_deg, origin.lon_deg, origin.alt_m))
    return _geodetic_to_ecef(np.radians(lat), np.radians(lon), alt)


def geodetic_to_enu(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike, origin: GeoPoint) -> FloatArray:
    """Positions (broadcast together) to ENU metres (..., 3) in the tangent plane at ``origin``."""
    lat, lon, alt = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (lat_deg, lon_deg, alt_m)))
    ecef = _geodetic_to_ecef(np.radians(lat), np.radians(lon), alt)
    return (ecef - _origin_ecef(origin)) @ _enu_rotation(origin).T


def enu_to_geodetic(enu_m: ArrayLike, origin: GeoPoint) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ENU metres (..., 3) at ``origin`` to (lat_deg, lon_deg, alt_m) arrays of shape (...)."""
    ecef = _as_vectors(enu_m) @ _enu_rotation(origin) + _origin_ecef(origin)
    lat_rad, lon_rad, alt_m = _ecef_to_geodetic(ecef)
    return np.degrees(lat_rad), np.degrees(lon_rad), alt_m


class TypeMask(enum.IntFlag):
    """POSITION_TARGET_TYPEMASK bits: a set bit means "ignore this field"."""

    X_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    Y_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    Z_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    VX_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    VY_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    VZ_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    AX_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    AY_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    AZ_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    FORCE_SET = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
    YAW_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    YAW_RATE_IGNORE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

    POSITION_IGNORE = X_IGNORE | Y_IGNORE | Z_IGNORE
    VELOCITY_IGNORE = VX_IGNORE | VY_IGNORE | VZ_IGNORE
    ACCELERATION_IGNORE = AX_IGNORE | AY_IGNORE | AZ_IGNORE


class UsedFields(NamedTuple):
    """Which groups of a SET_POSITION_TARGET_* message a type_mask leaves in use."""

    position: bool
    velocity: bool
    acceleration: bool
    yaw: bool
    yaw_rate: bool


def position_target_type_mask(
    *, position: bool, velocity: bool, acceleration: bool, yaw: bool, yaw_rate: bool
) -> int:
    """type_mask using exactly the given groups (True = used); FORCE_SET is never set.

    Position only, yaw and yaw rate ignored: 0b1101_1111_1000 = 3576 (0x0DF8).
    """
    mask = TypeMask(0)
    if not position:
        mask |= TypeMask.POSITION_IGNORE
    if not velocity:
        mask |= TypeMask.VELOCITY_IGNORE
    if not acceleration:
        mask |= TypeMask.ACCELERATION_IGNORE
    if not yaw:
        mask |= TypeMask.YAW_IGNORE
    if not yaw_rate:
        mask |= TypeMask.YAW_RATE_IGNORE
    return int(mask)


@functools.lru_cache(maxsize=1024)  # a few masks per ground station, thousands of setpoints a second
def used_fields(type_mask: int) -> UsedFields:
    """The groups a received type_mask uses.

    A group counts as used only if none of its ignore bits is set: a partial mask (say X
    and Y used, Z ignored) reads as that group unused, which is what ArduPilot does
    (PX4 honours single axes). FORCE_SET is not reported.
    """
    mask = int(type_mask)  # plain int arithmetic: IntFlag operators cost microseconds per setpoint
    return UsedFields(
        position=not mask & _POSITION_IGNORE,
        velocity=not mask & _VELOCITY_IGNORE,
        acceleration=not mask & _ACCELERATION_IGNORE,
        yaw=not mask & _YAW_IGNORE,
        yaw_rate=not mask & _YAW_RATE_IGNORE,
    )


_POSITION_IGNORE = int(TypeMask.POSITION_IGNORE)
_VELOCITY_IGNORE = int(TypeMask.VELOCITY_IGNORE)
_ACCELERATION_IGNORE = int(TypeMask.ACCELERATION_IGNORE)
_YAW_IGNORE = int(TypeMask.YAW_IGNORE)
_YAW_RATE_IGNORE = int(TypeMask.YAW_RATE_IGNORE)
