"""Following a target from its MAVLink reports: PX4's Follow-Me and ArduCopter's Follow mode.

Pure: target fixes (decoded from FOLLOW_TARGET or GLOBAL_POSITION_INT by the endpoint with
:mod:`protocol.track_report`, already in the fleet frame) and the parameters in, the reference
the vehicle tracks out. Positions are fleet ENU, m; headings are MAVLink's (from north,
clockwise, rad); the yaw of a reference is the fleet frame's (from east, anticlockwise).

* :class:`Px4FollowTarget`, after PX4's ``FlightTaskAutoFollowTarget`` (AUTO.FOLLOW_TARGET): the
  target's position and velocity through a second-order filter (1 rad/s, damping 0.7071); the
  vehicle sits FLW_TGT_DST from it at the orbit angle, which turns towards the target's course
  plus FLW_TGT_FA (180: behind) at up to FLW_TGT_MAX_VEL / FLW_TGT_DST rad/s and 2 / FLW_TGT_DST
  rad/s²; the course only changes while the target moves at 1 m/s or more, and both start at 0
  (north), as the task does when the mode is entered. The target's velocity is FOLLOW_TARGET's
  ``vel`` field whatever its est_capabilities bits (PX4's receiver copies it), else estimated from
  positions at least 0.5 s apart. Height FLW_TGT_HT above home
  (FLW_TGT_ALT_M 0 and 1, without terrain here) or above the target (2); more than 3 m from that
  height it climbs first and holds its horizontal position. Facing the target. A target unheard
  for 3 s (the estimator's GNSS_MESSAGE_STALE_TIMEOUT_MS) is lost: the vehicle holds where it
  is. Deviation: PX4's TargetEstimator (a complementary filter weighted by FLW_TGT_RS) is dead
  reckoning from the newest report here, a velocity estimated from positions blended with the
  last one by FLW_TGT_RS.
* :class:`ArduFollow`, after ArduPilot's ``AP_Follow`` and Copter's ``ModeFollow`` (mode 23):
  only reports of system FOLL_SYSID (0: the first heard, forgotten after 10 s of silence); once
  a FOLLOW_TARGET arrived, GLOBAL_POSITION_INT is ignored. The estimate is the newest report
  extrapolated with its velocity, shaped within FOLL_ACCEL_NE; invalid after 3 s without a report
  or beyond FOLL_DIST_MAX (the vehicle then stops and holds).
  The offset FOLL_OFS_X/Y/Z (NED, or forward-right-down of the target's heading with
  FOLL_OFS_TYPE 1) is added; all zero, it is set from where the vehicle is when it first has an
  estimate in the mode, and cleared again when the mode is left. Yaw per FOLL_YAW_BEHAVE
  (0 none, 1 face the lead, 2 the lead's heading, 3 direction of flight). Deviation: a report
  counts from its arrival (AP_Follow places it at the sender's jitter-corrected time_boot_ms).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_sim.param_table import INT8, INT16, INT32, ParameterTable, ParamSpec

# PX4 FlightTaskAutoFollowTarget.hpp and TargetEstimator.hpp.
PX4_FILTER_NATURAL_FREQUENCY_RADPS = 1.0
PX4_FILTER_DAMPING = 0.7071
PX4_STALE_TIMEOUT_S = 3.0
PX4_MIN_POSITION_FUSION_INTERVAL_S = 0.5  # MINIMUM_TIME_BETWEEN_POS_FUSIONS_MS
PX4_FILTER_RESET_AFTER_S = 1.5  # TARGET_ESTIMATOR_TIMEOUT_US: a longer gap restarts the filter at the report
PX4_COURSE_DEADZONE_MPS = 1.0
PX4_ORBIT_MAX_ACCEL_MPS2 = 2.0
PX4_ALT_ACCEPTANCE_M = 3.0
PX4_MIN_YAW_DISTANCE_M = 1.0
# ArduPilot AP_Follow.cpp.
ARDU_SYSID_TIMEOUT_S = 10.0
ARDU_TIMEOUT_S = 3.0  # AP_FOLLOW_TIMEOUT (FOLL_TIMEOUT in later ArduPilot; the 4.7-dev peer has no such parameter)
ARDU_SHAPING_TIME_CONSTANT_S = 0.5  # FOLL_ACCEL/FOLL_JERK: 2.5 m/s² reached in 0.5 s
ARDU_MIN_YAW_DISTANCE_M = 1.0
ARDU_MIN_FLIGHT_DIRECTION_SPEED_MPS = 1.0
FOLLOW_TARGET = "follow-target"
GLOBAL_POSITION = "global-position"


@dataclass(frozen=True, kw_only=True)
class TargetFix:
    """One report of the target, in the fleet frame.

    Attributes:
        pos_enu_m: its position, fleet ENU, m.
        vel_enu_mps: its velocity (None: the message carried none).
        heading_rad: its heading from north, clockwise (None: unknown).
        received_s: vehicle sim time it arrived, s.
        source: ``"follow-target"`` or ``"global-position"`` (the message it came in).
        vel_field_enu_mps: FOLLOW_TARGET's ``vel`` whatever its est_capabilities say (None: not
            finite, or another message), as PX4's receiver reads it; MAVSDK fills it but sets only
            the position bit.
    """

    pos_enu_m: np.ndarray
    vel_enu_mps: np.ndarray | None
    heading_rad: float | None
    received_s: float
    source: str
    vel_field_enu_mps: np.ndarray | None = None


@dataclass(frozen=True, kw_only=True)
class FollowReference:
    """What the vehicle tracks: position, velocity, acceleration (fleet ENU) and yaw (ENU, None: keep)."""

    pos_enu_m: np.ndarray
    vel_enu_mps: np.ndarray
    acc_enu_mps2: np.ndarray
    yaw_rad: float | None


def _predicted(fix: TargetFix, now_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The fix moved on with its own velocity to ``now_s``: (position, velocity)."""
    vel = fix.vel_enu_mps if fix.vel_enu_mps is not None else np.zeros(3)
    return fix.pos_enu_m + vel * max(now_s - fix.received_s, 0.0), vel


def _yaw_facing(from_enu_m: np.ndarray, to_enu_m: np.ndarray, min_distance_m: float) -> float | None:
    """The fleet-frame yaw looking from one point to another; None closer than ``min_distance_m``."""
    delta = to_enu_m[:2] - from_enu_m[:2]
    if math.hypot(*delta) <= min_distance_m:
        return None
    return math.atan2(delta[1], delta[0])


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


class _SecondOrderFilter:
    """A second-order reference model x'' = ω²(u - x) + 2ζω(u' - x'), optionally limited in |x''|."""

    def __init__(self, *, natural_frequency_radps: float, damping: float, accel_limit_mps2: float = math.inf) -> None:
        self.omega = natural_frequency_radps
        self.zeta = damping
        self.accel_limit_mps2 = accel_limit_mps2
        self.pos: np.ndarray | None = None
        self.vel = np.zeros(3)
        self.acc = np.zeros(3)

    def reset(self, pos: np.ndarray, vel: np.ndarray) -> None:
        self.pos, self.vel, self.acc = pos.copy(), vel.copy(), np.zeros(3)

    def update(self, dt_s: float, pos: np.ndarray, vel: np.ndarray) -> None:
        if self.pos is None:
            self.reset(pos, vel)
            return
        acc = self.omega ** 2 * (pos - self.pos) + 2.0 * self.zeta * self.omega * (vel - self.vel)
        norm = float(np.linalg.norm(acc))
        if norm > self.accel_limit_mps2:
            acc *= self.accel_limit_mps2 / norm
        self.vel = self.vel + acc * dt_s
        self.pos = self.pos + self.vel * dt_s
        self.acc = acc


@dataclass(frozen=True, kw_only=True)
class Px4FollowParams:
    """FLW_TGT_* as PX4 names them (follow_target_params.yaml)."""

    distance_m: float  # FLW_TGT_DST
    height_m: float  # FLW_TGT_HT
    angle_deg: float  # FLW_TGT_FA, 0 in front of the target's course, clockwise
    altitude_mode: int  # FLW_TGT_ALT_M: 0 above home, 1 above terrain (home here), 2 above the target
    max_tangential_mps: float  # FLW_TGT_MAX_VEL


class Px4FollowTarget:
    """AUTO.FOLLOW_TARGET's flight task, from the mode's entry on (a new one per entry, as in PX4)."""

    def __init__(self) -> None:
        self._fix: TargetFix | None = None
        self._fused: TargetFix | None = None  # the last report a velocity was estimated from
        self._estimated_vel = np.zeros(3)
        self._filter = _SecondOrderFilter(natural_frequency_radps=PX4_FILTER_NATURAL_FREQUENCY_RADPS,
                                          damping=PX4_FILTER_DAMPING)
        self._filtered_s = -math.inf
        self._course_rad = 0.0
        self._orbit_rad = 0.0
        self._orbit_rate_radps = 0.0

    def hear(self, fix: TargetFix, *, responsiveness: float) -> None:
        """A FOLLOW_TARGET from any system (PX4's receiver takes every sender's); ``responsiveness``
        is FLW_TGT_RS, the weight of the old velocity estimate when one is made from positions."""
        if fix.source != FOLLOW_TARGET:
            return
        vel = fix.vel_field_enu_mps
        if vel is None:
            fused = self._fused
            if fused is None:
                self._fused = fix
            elif fix.received_s - fused.received_s >= PX4_MIN_POSITION_FUSION_INTERVAL_S:
                measured = (fix.pos_enu_m - fused.pos_enu_m) / (fix.received_s - fused.received_s)
                self._estimated_vel = responsiveness * self._estimated_vel + (1.0 - responsiveness) * measured
                self._fused = fix
            vel = self._estimated_vel
        self._fix = TargetFix(pos_enu_m=fix.pos_enu_m, vel_enu_mps=vel, heading_rad=fix.heading_rad,
                              received_s=fix.received_s, source=fix.source)

    def target_lost(self, now_s: float) -> bool:
        return self._fix is None or now_s - self._fix.received_s > PX4_STALE_TIMEOUT_S

    def reference(self, now_s: float, dt_s: float, *, pos_enu_m: np.ndarray, home_up_m: float,
                  params: Px4FollowParams) -> FollowReference | None:
        """The reference this tick, or None to hold where the vehicle is (no target)."""
        if self.target_lost(now_s):
            return None
        assert self._fix is not None
        measured_pos, measured_vel = _predicted(self._fix, now_s)
        if now_s - self._filtered_s > PX4_FILTER_RESET_AFTER_S:
            self._filter.reset(measured_pos, measured_vel)
        else:
            self._filter.update(dt_s, measured_pos, measured_vel)
        self._filtered_s = now_s
        target_pos, target_vel = self._filter.pos, self._filter.vel
        assert target_pos is not None
        if (math.hypot(*target_vel[:2]) >= PX4_COURSE_DEADZONE_MPS
                and math.hypot(*measured_vel[:2]) >= PX4_COURSE_DEADZONE_MPS):
            self._course_rad = math.atan2(target_vel[0], target_vel[1])  # from north, clockwise
        distance = params.distance_m
        tangential = self._turn_orbit(dt_s, distance, params)
        # Orbit angle from north, clockwise: north = cos, east = sin.
        radial = np.array([math.sin(self._orbit_rad), math.cos(self._orbit_rad), 0.0])
        along = np.array([math.cos(self._orbit_rad), -math.sin(self._orbit_rad), 0.0])
        up = home_up_m + params.height_m if params.altitude_mode != 2 else target_pos[2] + params.height_m
        desired = target_pos + distance * radial
        desired[2] = up
        yaw = _yaw_facing(pos_enu_m, target_pos, PX4_MIN_YAW_DISTANCE_M)
        if abs(up - pos_enu_m[2]) >= PX4_ALT_ACCEPTANCE_M:
            # "Achieve target altitude first before controlling horizontally."
            return FollowReference(pos_enu_m=np.array([pos_enu_m[0], pos_enu_m[1], up]), vel_enu_mps=np.zeros(3),
                                   acc_enu_mps2=np.zeros(3), yaw_rad=yaw)
        vel = target_vel.copy()
        vel[:2] += tangential * along[:2]
        vel[2] = 0.0 if params.altitude_mode != 2 else target_vel[2]
        acc = -radial * (tangential ** 2 / distance)
        return FollowReference(pos_enu_m=desired, vel_enu_mps=vel, acc_enu_mps2=acc, yaw_rad=yaw)

    def _turn_orbit(self, dt_s: float, distance_m: float, params: Px4FollowParams) -> float:
        """Step the orbit angle towards course + follow angle, rate- and acceleration-limited; its
        tangential speed, m/s (positive: clockwise seen from above)."""
        goal = self._course_rad + math.radians(params.angle_deg)
        error = _wrap_pi(goal - self._orbit_rad)
        max_rate = params.max_tangential_mps / distance_m
        max_accel = PX4_ORBIT_MAX_ACCEL_MPS2 / distance_m
        wanted = math.copysign(min(max_rate, math.sqrt(2.0 * max_accel * abs(error))), error)
        step = max_accel * dt_s
        self._orbit_rate_radps = min(max(wanted, self._orbit_rate_radps - step), self._orbit_rate_radps + step)
        if abs(error) <= abs(self._orbit_rate_radps) * dt_s:
            self._orbit_rad, self._orbit_rate_radps = _wrap_pi(goal), 0.0
        else:
            self._orbit_rad = _wrap_pi(self._orbit_rad + self._orbit_rate_radps * dt_s)
        return self._orbit_rate_radps * distance_m


@dataclass(frozen=True, kw_only=True)
class ArduFollowParams:
    """FOLL_* as ArduPilot names them (AP_Follow.cpp var_info)."""

    enabled: bool  # FOLL_ENABLE
    sysid: int  # FOLL_SYSID, 0: the first sender heard
    dist_max_m: float  # FOLL_DIST_MAX, 0: no limit
    offset_type: int  # FOLL_OFS_TYPE: 0 NED, 1 relative to the lead's heading
    offset_m: tuple[float, float, float]  # FOLL_OFS_X, _Y, _Z
    yaw_behave: int  # FOLL_YAW_BEHAVE
    accel_ne_mps2: float  # FOLL_ACCEL_NE


class ArduFollow:
    """AP_Follow: which reports count, the target's estimate and the offset; and ModeFollow's reference.

    One per vehicle for its whole life (the library is), so the followed system id it picked
    stays across mode changes. ``offset_changed`` is called with (x, y, z) when it sets or
    clears the FOLL_OFS_* parameters itself.
    """

    def __init__(self) -> None:
        self._fix: TargetFix | None = None
        self._auto_sysid = False
        self._using_follow_target = False
        self._offsets_were_zero = False
        self._filter: _SecondOrderFilter | None = None

    def hear(self, fix: TargetFix, *, sender: int, own_sysid: int, params: ArduFollowParams) -> int | None:
        """A report from system ``sender``; returns the FOLL_SYSID to store when it adopts the sender
        (FOLL_SYSID 0), or the 0 to store when it forgets a silent one; None: no change."""
        if not params.enabled:
            return None
        new_sysid = None
        sysid = params.sysid
        if self._fix is None or fix.received_s - self._fix.received_s > ARDU_SYSID_TIMEOUT_S:
            if self._auto_sysid and sysid != 0:
                new_sysid, sysid = 0, 0
                self._auto_sysid = False
            self._using_follow_target = False
            self._filter = None
        if sender == own_sysid or (sysid != 0 and sender != sysid):
            return new_sysid
        if fix.source == GLOBAL_POSITION and self._using_follow_target:
            return new_sysid
        if params.offset_type == 1 and fix.heading_rad is None:
            return new_sysid  # a relative offset needs the lead's heading
        if fix.source == FOLLOW_TARGET:
            self._using_follow_target = True
        self._fix = fix
        if sysid == 0:
            self._auto_sysid = True
            self._filter = None  # a new lead: the shaping starts again from it
            return sender
        return new_sysid

    def estimate(self, now_s: float, *, pos_enu_m: np.ndarray, params: ArduFollowParams) -> tuple[np.ndarray, np.ndarray] | None:
        """The target's estimated (position, velocity) now, or None (no valid estimate)."""
        fix = self._fix
        if not params.enabled or fix is None or now_s - fix.received_s > ARDU_TIMEOUT_S:
            return None
        pos, vel = _predicted(fix, now_s)
        if params.dist_max_m > 0 and float(np.linalg.norm(pos - pos_enu_m)) > params.dist_max_m:
            return None
        return pos, vel

    def enter(self) -> None:
        """The mode was entered: the shaping starts again at the next estimate."""
        self._filter = None

    def offsets_to_set(self, now_s: float, *, pos_enu_m: np.ndarray,
                       params: ArduFollowParams) -> tuple[float, float, float] | None:
        """AP_Follow::init_offsets_if_required: FOLL_OFS_* (NED or forward-right-down) that keep the
        vehicle where it is from the target, when they are all zero and there is an estimate."""
        if any(params.offset_m):
            return None
        estimate = self.estimate(now_s, pos_enu_m=pos_enu_m, params=params)
        if estimate is None:
            return None
        self._offsets_were_zero = True
        east, north, up = (pos_enu_m - estimate[0]).tolist()
        ned = (north, east, -up)
        if params.offset_type == 1 and self._fix is not None and self._fix.heading_rad is not None:
            return _rotate_ned(ned, -self._fix.heading_rad)
        return ned

    def offsets_to_clear(self) -> bool:
        """AP_Follow::clear_offsets_if_required, as the mode is left: whether to zero FOLL_OFS_*."""
        cleared, self._offsets_were_zero = self._offsets_were_zero, False
        return cleared

    def reference(self, now_s: float, dt_s: float, *, pos_enu_m: np.ndarray, yaw_rad: float,
                  params: ArduFollowParams) -> FollowReference | None:
        """ModeFollow::run: the shaped estimate plus the offset, or None to stop and hold."""
        estimate = self.estimate(now_s, pos_enu_m=pos_enu_m, params=params)
        if estimate is None:
            self._filter = None
            return None
        target_pos, target_vel = estimate
        offset_ned = params.offset_m
        heading = self._fix.heading_rad if self._fix is not None else None
        if params.offset_type == 1 and heading is not None:
            offset_ned = _rotate_ned(offset_ned, heading)
        north, east, down = offset_ned
        goal = target_pos + np.array([east, north, -down])
        if self._filter is None:
            # FOLL_ACCEL_NE 0 turns the shaping off (AP_Follow's valid_kinematic_params).
            limit = params.accel_ne_mps2 if params.accel_ne_mps2 > 0 else math.inf
            self._filter = _SecondOrderFilter(natural_frequency_radps=1.0 / ARDU_SHAPING_TIME_CONSTANT_S,
                                              damping=1.0, accel_limit_mps2=limit)
            self._filter.reset(goal, target_vel)
        else:
            self._filter.update(dt_s, goal, target_vel)
        assert self._filter.pos is not None
        yaw: float | None = None
        if params.yaw_behave == 1:
            yaw = _yaw_facing(pos_enu_m, target_pos, ARDU_MIN_YAW_DISTANCE_M)
        elif params.yaw_behave == 2 and heading is not None:
            yaw = math.pi / 2.0 - heading
        elif params.yaw_behave == 3 and math.hypot(*self._filter.vel[:2]) > ARDU_MIN_FLIGHT_DIRECTION_SPEED_MPS:
            yaw = math.atan2(self._filter.vel[1], self._filter.vel[0])
        return FollowReference(pos_enu_m=self._filter.pos.copy(), vel_enu_mps=self._filter.vel.copy(),
                               acc_enu_mps2=self._filter.acc.copy(), yaw_rad=yaw)


# PX4 follow_target_params.yaml: names, defaults, bounds, types. The bounds are the table's own
# sanity limits where PX4 documents none (PX4 does not enforce its @min/@max on PARAM_SET).
PX4_FOLLOW_SPECS = [
    ParamSpec("FLW_TGT_HT", 8.0, 0.0, 1000.0, doc="follow height above home (or the target), m"),
    ParamSpec("FLW_TGT_DST", 8.0, 1.0, 100.0, doc="follow distance from the target, m"),
    ParamSpec("FLW_TGT_FA", 180.0, -180.0, 180.0, doc="follow angle, 0 in front of the target, clockwise, deg"),
    ParamSpec("FLW_TGT_ALT_M", 0, 0, 2, INT32, doc="altitude mode: 0 above home, 1 terrain (home here), 2 target"),
    ParamSpec("FLW_TGT_MAX_VEL", 5.0, 0.0, 20.0, doc="max tangential speed orbiting the target, m/s"),
    ParamSpec("FLW_TGT_RS", 0.1, 0.0, 1.0, doc="target estimator responsiveness (stored, not flown here)"),
]
# ArduPilot AP_Follow var_info (Copter), as ArduCopter 4.7.0-dev SITL lists them once enabled
# (tests/peers/test_follow.py). Deviation: the firmware lists the other FOLL_* only once
# FOLL_ENABLE is 1 (AP_PARAM_FLAG_ENABLE); here they are always there.
ARDU_FOLLOW_SPECS = [
    ParamSpec("FOLL_ENABLE", 0, 0, 1, INT8, doc="follow: 0 off, 1 on"),
    ParamSpec("FOLL_SYSID", 0, 0, 255, INT16, doc="system id to follow, 0: the first heard"),
    ParamSpec("FOLL_DIST_MAX", 100.0, 0.0, 1000.0, doc="lead farther than this is ignored, m (0: no limit)"),
    ParamSpec("FOLL_OFS_TYPE", 0, 0, 1, INT8, doc="offset frame: 0 NED, 1 relative to the lead's heading"),
    ParamSpec("FOLL_OFS_X", 0.0, -1000.0, 1000.0, doc="offset north/forward, m"),
    ParamSpec("FOLL_OFS_Y", 0.0, -1000.0, 1000.0, doc="offset east/right, m"),
    ParamSpec("FOLL_OFS_Z", 0.0, -1000.0, 1000.0, doc="offset down, m"),
    ParamSpec("FOLL_YAW_BEHAVE", 1, 0, 3, INT8, doc="yaw: 0 none, 1 face lead, 2 lead's heading, 3 flight direction"),
    ParamSpec("FOLL_POS_P", 0.1, 0.01, 1.0, doc="position P gain (stored, not flown here)"),
    ParamSpec("FOLL_ALT_TYPE", 1, 0, 3, INT8, doc="lead altitude: 0 absolute, 1 relative, 3 terrain"),
    ParamSpec("FOLL_OPTIONS", 0, 0, 1, INT16, doc="options bitmask (mount follows lead: no mount here)"),
    ParamSpec("FOLL_ACCEL_NE", 2.5, 0.0, 5.0, doc="estimate shaping horizontal acceleration, m/s²"),
    ParamSpec("FOLL_JERK_NE", 5.0, 0.0, 20.0, doc="estimate shaping horizontal jerk, m/s³ (stored, not flown)"),
    ParamSpec("FOLL_ACCEL_D", 2.5, 0.0, 2.5, doc="estimate shaping vertical acceleration, m/s² (stored)"),
    ParamSpec("FOLL_JERK_D", 5.0, 0.0, 5.0, doc="estimate shaping vertical jerk, m/s³ (stored)"),
    ParamSpec("FOLL_ACCEL_H", 90.0, 0.0, 90.0, doc="heading shaping angular acceleration, deg/s² (stored)"),
    ParamSpec("FOLL_JERK_H", 360.0, 0.0, 360.0, doc="heading shaping angular jerk, deg/s³ (stored)"),
]
ARDU_OFFSET_PARAMS = ("FOLL_OFS_X", "FOLL_OFS_Y", "FOLL_OFS_Z")


def px4_follow_params(table: ParameterTable) -> Px4FollowParams:
    """The FLW_TGT_* values of ``table``."""
    return Px4FollowParams(distance_m=table["FLW_TGT_DST"], height_m=table["FLW_TGT_HT"],
                           angle_deg=table["FLW_TGT_FA"], altitude_mode=int(table["FLW_TGT_ALT_M"]),
                           max_tangential_mps=table["FLW_TGT_MAX_VEL"])


def ardu_follow_params(table: ParameterTable) -> ArduFollowParams:
    """The FOLL_* values of ``table``."""
    return ArduFollowParams(enabled=bool(table["FOLL_ENABLE"]), sysid=int(table["FOLL_SYSID"]),
                            dist_max_m=table["FOLL_DIST_MAX"], offset_type=int(table["FOLL_OFS_TYPE"]),
                            offset_m=tuple(table[name] for name in ARDU_OFFSET_PARAMS),  # type: ignore[arg-type]
                            yaw_behave=int(table["FOLL_YAW_BEHAVE"]), accel_ne_mps2=table["FOLL_ACCEL_NE"])


def _rotate_ned(vec: tuple[float, float, float], angle_rad: float) -> tuple[float, float, float]:
    """AP_Follow::rotate_vector: (x, y, z) turned clockwise by ``angle_rad`` about down."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    x, y, z = vec
    return x * c - y * s, y * c + x * s, z


__all__ = ["TargetFix", "FollowReference", "Px4FollowTarget", "Px4FollowParams", "ArduFollow", "ArduFollowParams",
           "PX4_FOLLOW_SPECS", "ARDU_FOLLOW_SPECS", "ARDU_OFFSET_PARAMS", "px4_follow_params", "ardu_follow_params"]
