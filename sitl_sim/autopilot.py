"""The per-vehicle autopilot: arming, modes, takeoff, landing, setpoints and failsafes.

No I/O: the MAVLink endpoint decodes packets into calls on an :class:`Autopilot` and turns
its events into STATUSTEXT. Positions here are in the fleet frame of the paper (ENU, m).

Two personalities follow their family's documented behaviour; what the ground station relies
on (modes, frames, refusal results, parameter names and defaults) is each family's
:class:`protocol.autopilot_family.AutopilotFamily` (:data:`protocol.px4.PX4`,
:data:`protocol.ardupilot.ARDUCOPTER`), the personality's :attr:`Autopilot.facts`:

* :class:`Px4Autopilot`: PX4 modes (POSCTL, AUTO.*, OFFBOARD), as Commander's
  UserModeIntention takes them: any mode while disarmed (OFFBOARD without setpoints too);
  armed, OFFBOARD is refused with MAV_RESULT_TEMPORARILY_REJECTED unless a setpoint arrived
  within COM_OF_LOSS_T (offboard is available at once and lost after COM_OF_LOSS_T without a
  setpoint, so MAVSDK's "one setpoint, then start()" works); after a disarm the mode is the
  last one the user chose that allows
  arming (a NAV_LAND from OFFBOARD ends in OFFBOARD). When the setpoints stop for
  COM_OF_LOSS_T it falls back to AUTO.LOITER, then lands after SIM_OBL_LAND_T. NAV_TAKEOFF is
  taken in any state (Navigator's Takeoff: param7 AMSL, NaN MIS_TAKEOFF_ALT above the vehicle,
  never below it; disarmed it waits in AUTO.TAKEOFF for the arming). Local targets in
  MAV_FRAME_LOCAL_NED and MAV_FRAME_BODY_NED only. Refused arm/disarm: TEMPORARILY_REJECTED,
  as PX4's commander answers.
* :class:`ArduCopterAutopilot`: ArduCopter mode numbers. NAV_TAKEOFF only in GUIDED while
  armed and landed, param7 relative to home; position targets accepted once airborne in
  GUIDED; the velocity and acceleration of a target stop after GUID_TIMEOUT (3 s), its
  position is held. Refused arm/disarm/takeoff, and a mode it lacks ("No such mode N"):
  MAV_RESULT_FAILED, as ArduPilot answers. Its pre-arm checks are the current mode's: one that
  needs a position waits for the EKF to use GPS (:mod:`sitl_sim.boot`).
  GCS failsafe (ArduCopter events.cpp, failsafe_gcs_check): once a HEARTBEAT from system
  MAV_GCS_SYSID has been heard, FS_GCS_TIMEOUT s without one trigger FS_GCS_ENABLE's action
  ("GCS Failsafe"): disarm if armed on the ground; LAND holds for 4 s, then descends
  (set_mode_land_with_pause); a vehicle already in LAND keeps landing. When the heartbeat
  returns the failsafe clears ("GCS Failsafe Cleared") and the mode stays. Deviation: stock
  ArduCopter defaults FS_GCS_ENABLE to 0 (off); here it is 5 (always land), so a swarm
  whose ground station dies lands instead of hovering until its batteries are flat.

Setpoint fence (both families): a position target, or a NAV_TAKEOFF altitude, outside the
family's fence is refused with a STATUSTEXT (at most one a second): ArduCopter FENCE_ENABLE,
FENCE_RADIUS (horizontal distance from home, m) and FENCE_ALT_MAX (height above home, m), as
AC_Fence::check_destination_within_fence rejects GUIDED destinations; PX4 GF_MAX_HOR_DIST and
GF_MAX_VER_DIST (0 = off). Both ship off, as the firmware does (FENCE_ENABLE 0 with a 150 m
radius, both PX4 limits 0). Velocity-only targets are not checked.
PX4's data-link-loss failsafe (NAV_DLL_ACT) is off by default in PX4 and not modelled: its
offboard-loss failsafe covers a dead ground station.

Both arm only once booted (:mod:`sitl_sim.boot`), and a takeoff from the ground spools up first
(MOT_SPOOL_TIME, COM_SPOOLUP_TIME; landed state ON_GROUND meanwhile), then climbs speeding up
and slowing down at the family's rate (WPNAV_ACCEL_Z; MPC_TKO_SPEED over MPC_TKO_RAMP_T).

Without an RC link the manual modes (STABILIZE, ALT_HOLD, POSCTL, ...) hold position, as a
vehicle with centred sticks would.

Follow modes (:mod:`sitl_sim.follow`, fed by the endpoint's FOLLOW_TARGET and GLOBAL_POSITION_INT):
PX4's AUTO.FOLLOW_TARGET (FLW_TGT_*) and ArduCopter's FOLLOW (mode 23, FOLL_*; refused with
"Set FOLL_ENABLE = 1" and MAV_RESULT_FAILED while FOLL_ENABLE is 0). Airborne only; without a
target they hold where the vehicle is.
"""
from __future__ import annotations

import abc
import enum
import math
from dataclasses import dataclass, field

import numpy as np

from typing import ClassVar

from protocol import ardupilot, modes, px4
from protocol.ardupilot import ARDUCOPTER
from protocol.autopilot_family import AutopilotFamily
from protocol.dialect import mavlink
from protocol.px4 import PX4
from sitl_sim.boot import Boot, make_boot
from sitl_sim.control import DEFAULT_LAMBDAS
from sitl_sim.follow import (ARDU_FOLLOW_SPECS, ARDU_OFFSET_PARAMS, PX4_FOLLOW_SPECS, ArduFollow, FollowReference,
                             Px4FollowTarget, TargetFix, ardu_follow_params, px4_follow_params)
from sitl_sim.mission_flight import (COPTER_MISSION_FAMILY, COPTER_MISSION_PARAMS, PX4_MISSION_FAMILY,
                                     PX4_MISSION_PARAMS, MissionFlight)
from sitl_sim.param_table import INT8, INT16, INT32, REAL32, ParameterTable, ParamSpec

MAX_ABS_POSITION_M = 100_000.0
MAX_ABS_VELOCITY_MPS = 50.0
MAX_ABS_ACCELERATION_MPS2 = 50.0
LANDED_SPEED_MPS = 0.3
TAKEOFF_DONE_TOLERANCE_M = 0.3
FENCE_TEXT_INTERVAL_S = 1.0  # a stream of refused setpoints says so once a second, not 20 times
FAILSAFE_LAND_PAUSE_S = 4.0  # ArduCopter LAND_WITH_DELAY_MS: a failsafe landing holds this long first

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED


class Behaviour(enum.Enum):
    """What the vehicle is doing, whatever its family calls the mode."""

    HOLD = "hold"
    TAKEOFF = "takeoff"
    EXTERNAL = "external"  # OFFBOARD / GUIDED: tracks the GCS's setpoints
    LAND = "land"
    RTL = "rtl"
    FOLLOW = "follow"  # AUTO.FOLLOW_TARGET / FOLLOW: flies after a target's reports (sitl_sim.follow)
    MISSION = "mission"  # AUTO.MISSION / AUTO: flies the uploaded mission (sitl_sim.mission_flight)


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE values, as EXTENDED_SYS_STATE reports them."""

    ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
    LANDING = mavlink.MAV_LANDED_STATE_LANDING


@dataclass
class Target:
    """An external setpoint in the fleet frame (ENU); None fields are not commanded."""

    pos_m: np.ndarray | None = None
    vel_mps: np.ndarray | None = None
    acc_mps2: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None

    def problem(self) -> str | None:
        """Why this target must not be applied, or None if it is sane."""
        for name, value, limit in (("position", self.pos_m, MAX_ABS_POSITION_M),
                                   ("velocity", self.vel_mps, MAX_ABS_VELOCITY_MPS),
                                   ("acceleration", self.acc_mps2, MAX_ABS_ACCELERATION_MPS2)):
            if value is None:
                continue
            # Python floats: numpy's reductions on 3-vectors cost tens of µs per setpoint.
            components = value.tolist() if type(value) is np.ndarray else np.asarray(value, float).ravel().tolist()
            # Each |c| is at most the sum, which is NaN or inf if any c is: one cheap test for the common case.
            if sum(map(abs, components)) <= limit:
                continue
            if all(abs(c) <= limit for c in components):  # False for NaN too
                continue
            if not all(map(math.isfinite, components)):
                return f"{name} not finite"
            return f"{name} beyond {limit:g}"
        for name, scalar, limit in (("yaw", self.yaw_rad, 4 * math.pi), ("yaw rate", self.yaw_rate_radps, 20.0)):
            if scalar is not None and not (math.isfinite(scalar) and abs(scalar) <= limit):
                return f"{name} out of range"
        if self.pos_m is None and self.vel_mps is None and self.acc_mps2 is None:
            return "no position, velocity or acceleration"
        return None


@dataclass
class VehicleView:
    """What the autopilot senses of its vehicle this tick (fleet frame, ENU)."""

    pos_m: np.ndarray
    vel_mps: np.ndarray
    yaw_rad: float
    on_ground: bool


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


# Shared defaults of ReferenceRow: every vehicle makes a row on every tick, and nobody writes
# into one (the fleet copies the rows into its Reference), so they need not be fresh arrays.
_ZERO_3 = _read_only(np.zeros(3))
_TRACK_ALL = _read_only(np.ones(3, bool))
_TRACK_NONE = _read_only(np.zeros(3, bool))


@dataclass
class ReferenceRow:
    """One vehicle's row of :class:`sitl_sim.control.Reference` (arrays read-only, not to be written)."""

    pos_m: np.ndarray
    vel_mps: np.ndarray = field(default_factory=lambda: _ZERO_3)
    acc_mps2: np.ndarray = field(default_factory=lambda: _ZERO_3)
    track_pos: np.ndarray = field(default_factory=lambda: _TRACK_ALL)
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    track_yaw: bool = True


def _common_specs(facts: AutopilotFamily, *, sysid_type: int, tilt_type: int) -> list[ParamSpec]:
    """The parameters of both families: the controller's gains, the tilt limit and the system id,
    the last two of the MAV_PARAM_TYPE the family's firmware gives them."""
    specs = [ParamSpec(f"BS_LAMBDA{i}", lam, 0.01, 100.0, doc="backstepping gain λ (eq. 36-43), 1/s")
             for i, lam in enumerate(DEFAULT_LAMBDAS, start=1)]
    scale = facts.tilt_units_per_deg
    specs.append(ParamSpec(facts.tilt.name, facts.tilt.default, 5.0 * scale, 70.0 * scale, tilt_type,
                           doc="tilt limit"))
    specs.append(ParamSpec(facts.sysid_param, 1, 1, 255, sysid_type,
                           doc="system id (read-only here; set with --sysid-base)"))
    return specs


class Autopilot(MissionFlight, abc.ABC):
    """Shared state machine; the subclasses supply their family's rules, :attr:`facts` its facts."""

    facts: ClassVar[AutopilotFamily]

    def __init__(self, *, system_id: int, home_enu_m: np.ndarray, params: ParameterTable, boot: Boot) -> None:
        self.system_id = system_id
        self.boot = boot
        self.home_enu_m = np.asarray(home_enu_m, float).copy()
        self.params = params
        self.armed = False
        self.mode = self.facts.boot_mode
        self.behaviour = self.behaviour_of(self.mode)
        self.landed_state = LandedState.ON_GROUND
        self.target: Target | None = None
        self.target_received_s = -math.inf
        self.events: list[tuple[int, str]] = []
        self._hold_m: np.ndarray | None = None
        self._hold_yaw = 0.0
        self._carrot_m: np.ndarray | None = None
        self._carrot_speed_mps = 0.0
        self._target_row: tuple[Target, float, ReferenceRow] | None = None  # (target, hold yaw, its row)
        self._takeoff_alt_m = 0.0
        self._landed_since_s: float | None = None
        self._has_flown = False
        self._last_setpoint_s = -math.inf
        self._now_s = 0.0
        self._tick_s = 0.02
        self._view: VehicleView | None = None
        self._land_pause_until_s = -math.inf
        self._fence_text_s = -math.inf
        self._spool_until_s = -math.inf
        self._following = False  # the follow mode had a reference on the last tick

    # ----- the family's rules (overridden) -----
    @abc.abstractmethod
    def behaviour_of(self, mode: str) -> Behaviour:
        """What the vehicle does in ``mode``."""

    @property
    def family(self) -> str:
        """The family's name ("px4", "ardupilot")."""
        return self.facts.name

    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of the current mode."""
        return self.facts.custom_mode(self.mode)

    def base_mode(self) -> int:
        """HEARTBEAT.base_mode flags, as the family sets them."""
        return self.facts.base_mode(self.mode, armed=self.armed)

    @property
    def tilt_limit_rad(self) -> float:
        """The tilt limit its parameter sets (degrees or centidegrees, as the family has it), rad."""
        return math.radians(self.params[self.facts.tilt.name] * (1.0 / self.facts.tilt_units_per_deg))

    @abc.abstractmethod
    def takeoff(self, param7: float, home_alt_amsl_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF with its param7 (the family reads it), home at ``home_alt_amsl_m``: its MAV_RESULT."""

    @abc.abstractmethod
    def reposition(self, goal_m: np.ndarray, speed_mps: float | None, *, change_mode: bool) -> int:
        """MAV_CMD_DO_REPOSITION to ``goal_m`` (fleet ENU) at ``speed_mps`` (None: the family's default);
        ``change_mode``: its MAV_DO_REPOSITION_FLAGS_CHANGE_MODE flag. Its MAV_RESULT."""

    @abc.abstractmethod
    def unknown_mode_result(self, params: tuple[float, ...]) -> int:
        """The MAV_RESULT of a MAV_CMD_DO_SET_MODE (params 1..7) naming a mode the family lacks; says why."""

    def mode_change_problem(self, mode: str) -> str | None:
        return None

    def prearm_ok(self, now_s: float) -> bool:
        """Whether its pre-arm checks pass at ``now_s`` in the current mode (it may arm; SYS_STATUS's bit)."""
        return self.boot.armable(now_s)

    def target_problem(self) -> str | None:
        """Why an external target is ignored in the current state (None: it is taken)."""
        return None

    def fence_limits_m(self) -> tuple[float, float]:
        """(horizontal distance from home, height above home) a target may have, m; inf: no limit."""
        return math.inf, math.inf

    def fence_problem(self, pos_m: np.ndarray) -> str | None:
        """Why a position (fleet frame, ENU) lies outside the setpoint fence, or None."""
        radius_m, alt_max_m = self.fence_limits_m()
        if radius_m == math.inf and alt_max_m == math.inf:  # the default: no arithmetic on every setpoint
            return self.uploaded_fence_problem(pos_m)
        (east, north, up), (home_e, home_n, home_u) = pos_m.tolist(), self.home_enu_m.tolist()
        east, north, up = east - home_e, north - home_n, up - home_u
        if up > alt_max_m:
            return f"Target outside fence: {up:.0f} m above home > {alt_max_m:g}"
        distance = math.hypot(east, north)
        if distance > radius_m:
            return f"Target outside fence: {distance:.0f} m from home > {radius_m:g}"
        return self.uploaded_fence_problem(pos_m)

    def heard_heartbeat(self, system_id: int) -> None:
        """A HEARTBEAT from another system (a GCS) arrived; families with a GCS failsafe note it."""

    def hear_target(self, fix: TargetFix, sender: int) -> None:
        """A report of a target (FOLLOW_TARGET, GLOBAL_POSITION_INT) from system ``sender``; the
        family's follow mode keeps what it takes (:mod:`sitl_sim.follow`)."""

    def _follow_reference(self, now_s: float, view: VehicleView) -> FollowReference | None:
        """The follow mode's reference this tick (None: hold where the vehicle is)."""
        return None

    @property
    @abc.abstractmethod
    def disarm_delay_s(self) -> float:
        """Auto-disarm delay on the ground, s."""

    @property
    @abc.abstractmethod
    def takeoff_speed_mps(self) -> float:
        """Climb speed of a takeoff, m/s."""

    @property
    @abc.abstractmethod
    def takeoff_accel_mps2(self) -> float:
        """How fast a takeoff's climb speeds up and slows down, m/s²."""

    @property
    @abc.abstractmethod
    def spool_up_s(self) -> float:
        """How long the motors spool up on the ground before a takeoff climbs, s (landed state ON_GROUND meanwhile)."""

    @property
    @abc.abstractmethod
    def land_speed_mps(self) -> float:
        """Descent speed when landing, m/s."""

    @property
    @abc.abstractmethod
    def rtl_speed_mps(self) -> float:
        """Horizontal speed of a return to launch, m/s."""

    @property
    @abc.abstractmethod
    def rtl_alt_m(self) -> float:
        """Return-to-launch altitude above home, m."""

    # ----- inputs -----
    def say(self, severity: int, text: str) -> None:
        self.events.append((severity, text[:50]))

    def arm(self, arm: bool, *, force: bool) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            if not force and not self.prearm_ok(self._now_s):
                self.say(mavlink.MAV_SEVERITY_CRITICAL, self.boot.texts.arm_refused)
                return self.facts.refused_result
            if self._view is not None and not self._view.on_ground and not force:
                self.say(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: not landed")
                return self.facts.refused_result
            if self.behaviour in (Behaviour.LAND, Behaviour.RTL) and not force:
                self.say(mavlink.MAV_SEVERITY_CRITICAL, f"Arming denied: mode {self.mode} not armable")
                return self.facts.refused_result
            self.armed = True
            self._has_flown = False
            self._landed_since_s = self._now_s
            self.say(mavlink.MAV_SEVERITY_INFO, "Armed")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if self.landed_state != LandedState.ON_GROUND and not force:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return self.facts.refused_result
        self._disarm("Disarmed")
        return ACCEPTED

    def set_mode(self, mode: str) -> int:
        problem = self.mode_change_problem(mode)
        if problem is not None:
            self.say(mavlink.MAV_SEVERITY_WARNING, problem)
            return TEMPORARILY_REJECTED
        problem = self.mission_mode_problem() if mode == self.mission_family.mode else None
        if problem is not None:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, problem)
            return self.facts.refused_result
        self._enter(mode)
        return ACCEPTED

    def _takeoff_fence_problem(self, altitude_m: float) -> str | None:
        """Why a takeoff to ``altitude_m`` above home is outside the fence, or None."""
        alt_max_m = self.fence_limits_m()[1]
        return f"Takeoff denied: {altitude_m:.0f} m above fence {alt_max_m:g} m" if altitude_m > alt_max_m else None

    def _height_m(self) -> float:
        """The vehicle's height above home now, m (0 before its first tick)."""
        return float(self._view.pos_m[2] - self.home_enu_m[2]) if self._view is not None else 0.0

    def land(self) -> int:
        self._enter(self.facts.land_mode)
        return ACCEPTED

    def return_to_launch(self) -> int:
        self._enter(self.facts.rtl_mode)
        return ACCEPTED

    def offer_target(self, target: Target) -> bool:
        """A SET_POSITION_TARGET_* in the fleet frame; returns whether it was taken."""
        problem = target.problem()
        if problem is not None:
            self.say(mavlink.MAV_SEVERITY_WARNING, f"Setpoint rejected: {problem}")
            return False
        return self.offer_sane_target(target)

    def offer_sane_target(self, target: Target) -> bool:
        """:meth:`offer_target` of a target whose values :meth:`Target.problem` passes (checked by the caller,
        :mod:`sitl_sim.setpoint_batch` for a whole batch): the fence and the mode decide."""
        if target.pos_m is not None:
            outside = self.fence_problem(target.pos_m)
            if outside is not None:
                # Refused, as a non-finite one: it does not keep an offboard stream alive either.
                if self._now_s - self._fence_text_s >= FENCE_TEXT_INTERVAL_S:
                    self._fence_text_s = self._now_s
                    self.say(mavlink.MAV_SEVERITY_WARNING, outside)
                return False
        self._last_setpoint_s = self._now_s
        if self.target_problem() is not None:
            return False
        self.target = target
        self.target_received_s = self._now_s
        return True

    # ----- the tick -----
    def update(self, now_s: float, view: VehicleView) -> tuple[ReferenceRow, bool]:
        """Advance the state machine; return the reference to track and motors-on."""
        self._now_s = now_s
        self._view = view
        # The common tick of a big fleet: armed, airborne, tracking an external target, nothing due. Every test
        # the full path (_update) would make on such a tick is made here, cheaper; it would then only note that
        # the vehicle has flown, find the fence clear and fly the target (its cached row if it has not changed).
        if self.armed and self.behaviour is Behaviour.EXTERNAL and self.landed_state is LandedState.IN_AIR \
                and self.target is not None and not view.on_ground and now_s < self.boot.next_event_s \
                and self.uploaded_fence() is None and self._failsafes_quiet(now_s):
            self._has_flown = True
            self._fence_breached = False
            return self._target_reference(view), True
        return self._update(now_s, view)

    def _failsafes_quiet(self, now_s: float) -> bool:
        """Whether :meth:`_failsafes` would do nothing at ``now_s`` to an armed, airborne vehicle in the external
        mode with a target (False: let it run)."""
        return False

    def _update(self, now_s: float, view: VehicleView) -> tuple[ReferenceRow, bool]:
        """:meth:`update`, every test made."""
        if now_s >= self.boot.next_event_s:
            self.boot.update(now_s, armed=self.armed, say=self.say)
        self._failsafes(now_s, view)
        self._check_uploaded_fence(view)
        self._landing_logic(now_s, view)
        if not self.armed:
            self._hold_m = view.pos_m.copy()
            self._hold_yaw = view.yaw_rad
            return ReferenceRow(pos_m=view.pos_m.copy(), yaw_rad=view.yaw_rad), False
        return self._reference(now_s, view), True

    def _reference(self, now_s: float, view: VehicleView) -> ReferenceRow:
        dt = self._tick_s
        if self.behaviour is Behaviour.TAKEOFF:
            goal = self._hold_xy_at(self._takeoff_alt_m)
            if self.landed_state == LandedState.ON_GROUND and goal[2] - view.pos_m[2] > TAKEOFF_DONE_TOLERANCE_M:
                if now_s < self._spool_until_s:
                    # Spooling up: still on the ground, as the firmware's land detector says.
                    return ReferenceRow(pos_m=np.array([view.pos_m[0], view.pos_m[1], -1.0]), yaw_rad=self._hold_yaw)
                self.landed_state = LandedState.TAKEOFF
            row = self._carrot_towards(goal, self.takeoff_speed_mps, dt, self.takeoff_accel_mps2)
            if abs(view.pos_m[2] - goal[2]) < TAKEOFF_DONE_TOLERANCE_M:
                self._takeoff_done(view)
            return row
        if self.behaviour is Behaviour.LAND:
            pos = self._hold_m if self._hold_m is not None else view.pos_m
            if now_s < self._land_pause_until_s:
                return ReferenceRow(pos_m=pos.copy(), yaw_rad=self._hold_yaw)
            return ReferenceRow(pos_m=pos.copy(), vel_mps=np.array([0.0, 0.0, -self.land_speed_mps]),
                                track_pos=np.array([True, True, False]), yaw_rad=self._hold_yaw)
        if self.behaviour is Behaviour.RTL:
            return self._rtl_reference(view, dt)
        if self.behaviour is Behaviour.FOLLOW and self.landed_state != LandedState.ON_GROUND:
            return self._follow_row(self._follow_reference(now_s, view), view)
        if self.behaviour is Behaviour.MISSION:
            return self._mission_reference(now_s, view)
        if self.behaviour is Behaviour.EXTERNAL and self.target is not None and self.landed_state != LandedState.ON_GROUND:
            return self._target_reference(view)
        if self.landed_state == LandedState.ON_GROUND:
            # Armed on the ground with nothing to do: idle thrust, resting.
            return ReferenceRow(pos_m=np.array([view.pos_m[0], view.pos_m[1], -1.0]), yaw_rad=view.yaw_rad)
        pos = self._hold_m if self._hold_m is not None else view.pos_m
        return ReferenceRow(pos_m=pos.copy(), yaw_rad=self._hold_yaw)

    def set_tick(self, dt_s: float) -> None:
        self._tick_s = dt_s

    def _target_reference(self, view: VehicleView) -> ReferenceRow:
        t = self.target
        assert t is not None
        # The same target gives the same row (the fleet rewrites a vehicle's reference only when
        # its row changes), unless the row holds the vehicle's present position.
        cached = self._target_row
        if cached is not None and cached[0] is t and cached[1] == self._hold_yaw:
            return cached[2]
        # The target's arrays go into the row as they are: neither is ever written (this runs
        # for every vehicle on every tick, so copies count).
        track = _TRACK_ALL if t.pos_m is not None else _TRACK_NONE
        pos = t.pos_m if t.pos_m is not None else view.pos_m.copy()
        vel = t.vel_mps if t.vel_mps is not None else _ZERO_3
        acc = t.acc_mps2 if t.acc_mps2 is not None else _ZERO_3
        if t.yaw_rad is not None:
            row = ReferenceRow(pos_m=pos, vel_mps=vel, acc_mps2=acc, track_pos=track, yaw_rad=t.yaw_rad)
        elif t.yaw_rate_radps is not None:
            row = ReferenceRow(pos_m=pos, vel_mps=vel, acc_mps2=acc, track_pos=track,
                               yaw_rate_radps=t.yaw_rate_radps, track_yaw=False)
        else:
            row = ReferenceRow(pos_m=pos, vel_mps=vel, acc_mps2=acc, track_pos=track, yaw_rad=self._hold_yaw)
        self._target_row = (t, self._hold_yaw, row) if t.pos_m is not None else None
        return row

    def _follow_row(self, ref: FollowReference | None, view: VehicleView) -> ReferenceRow:
        """A follow reference as a row; without one, hold where the vehicle was when it went missing."""
        if ref is None:
            if self._hold_m is None or self._following:
                self._hold_m = view.pos_m.copy()
            self._following = False
            return ReferenceRow(pos_m=self._hold_m.copy(), yaw_rad=self._hold_yaw)
        self._following = True
        if ref.yaw_rad is not None:
            self._hold_yaw = ref.yaw_rad
        return ReferenceRow(pos_m=ref.pos_enu_m, vel_mps=ref.vel_enu_mps, acc_mps2=ref.acc_enu_mps2,
                            yaw_rad=self._hold_yaw)

    def _hold_xy_at(self, alt_above_home_m: float) -> np.ndarray:
        base = self._hold_m if self._hold_m is not None else self.home_enu_m
        return np.array([base[0], base[1], self.home_enu_m[2] + alt_above_home_m])

    def _carrot_towards(self, goal: np.ndarray, speed_mps: float, dt_s: float,
                        accel_mps2: float = math.inf) -> ReferenceRow:
        """A reference moving towards ``goal`` at up to ``speed_mps``, speeding up and slowing down to
        stop there at ``accel_mps2`` (inf: at once), with its velocity and acceleration fed forward."""
        if self._carrot_m is None:
            self._carrot_m = self._view.pos_m.copy() if self._view is not None else goal.copy()
            self._carrot_speed_mps = 0.0
        offset = goal - self._carrot_m
        distance = float(np.linalg.norm(offset))
        previous = self._carrot_speed_mps
        speed = min(speed_mps, previous + accel_mps2 * dt_s, math.sqrt(2.0 * accel_mps2 * distance))
        step = speed * dt_s
        if distance <= step or distance < 1e-6:
            self._carrot_m = goal.copy()
            self._carrot_speed_mps = 0.0
            return ReferenceRow(pos_m=goal.copy(), yaw_rad=self._hold_yaw)
        direction = offset / distance
        self._carrot_m = self._carrot_m + direction * step
        self._carrot_speed_mps = speed
        acc = direction * ((speed - previous) / dt_s) if math.isfinite(accel_mps2) else _ZERO_3
        return ReferenceRow(pos_m=self._carrot_m.copy(), vel_mps=direction * speed, acc_mps2=acc,
                            yaw_rad=self._hold_yaw)

    def _rtl_reference(self, view: VehicleView, dt_s: float) -> ReferenceRow:
        alt = max(self.rtl_alt_m, view.pos_m[2] - self.home_enu_m[2])
        destination = self.rtl_destination_m(view.pos_m)  # home or a rally point
        above_home = np.array([destination[0], destination[1], self.home_enu_m[2] + alt])
        climb = np.array([view.pos_m[0], view.pos_m[1], above_home[2]])
        if self._carrot_m is None or self._carrot_m[2] < above_home[2] - 0.5:
            goal = climb if view.pos_m[2] < above_home[2] - 0.5 else above_home
        else:
            goal = above_home
        row = self._carrot_towards(goal, self.rtl_speed_mps, dt_s)
        if np.linalg.norm(view.pos_m[:2] - above_home[:2]) < 1.0 and np.array_equal(self._carrot_m, above_home):
            self._hold_m = above_home
            self.behaviour = Behaviour.LAND
            self.landed_state = LandedState.LANDING
            self.say(mavlink.MAV_SEVERITY_INFO, "RTL: landing")
        return row

    # ----- transitions -----
    def _enter(self, mode: str) -> None:
        view = self._view
        self.mode = mode
        self.behaviour = self.behaviour_of(mode)
        self._carrot_m = None
        self._land_pause_until_s = -math.inf
        if view is not None:
            self._hold_m = view.pos_m.copy()
            self._hold_yaw = view.yaw_rad
        if self.behaviour is Behaviour.EXTERNAL:
            self.target = None
        if self.behaviour is Behaviour.LAND and self.landed_state != LandedState.ON_GROUND:
            self.landed_state = LandedState.LANDING
        self.say(mavlink.MAV_SEVERITY_INFO, f"Mode {mode}")
        self._mission_entered() if self.behaviour is Behaviour.MISSION else self._mission_left()

    def _start_takeoff(self) -> None:
        """Climb to ``_takeoff_alt_m``: from the ground after the spool-up (ON_GROUND, then TAKEOFF); in the
        air at once (the landed state stays IN_AIR)."""
        self.behaviour = Behaviour.TAKEOFF
        self._carrot_m = None
        self._spool_until_s = self._now_s + self.spool_up_s
        self.say(mavlink.MAV_SEVERITY_INFO, f"Takeoff to {self._takeoff_alt_m:.1f} m")

    def _takeoff_done(self, view: VehicleView) -> None:
        if not view.on_ground:
            self.landed_state = LandedState.IN_AIR
        self._hold_m = self._hold_xy_at(self._takeoff_alt_m)
        self.behaviour = self.behaviour_of(self.mode)
        self.say(mavlink.MAV_SEVERITY_INFO, "Takeoff complete")

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.landed_state = LandedState.ON_GROUND
        self.target = None
        self._auto_armed = False
        self.say(mavlink.MAV_SEVERITY_INFO, why)

    def _landing_logic(self, now_s: float, view: VehicleView) -> None:
        if not self.armed:
            return
        resting = view.on_ground and abs(view.vel_mps[2]) < LANDED_SPEED_MPS
        if self.landed_state != LandedState.ON_GROUND:
            self._has_flown = True
        if self.landed_state in (LandedState.IN_AIR, LandedState.LANDING) and resting:
            self.landed_state = LandedState.ON_GROUND
            self._landed_since_s = now_s
            self.say(mavlink.MAV_SEVERITY_INFO, "Landed")
        elif self.landed_state == LandedState.ON_GROUND and not view.on_ground and view.pos_m[2] > 0.5:
            self.landed_state = LandedState.IN_AIR
            self._landed_since_s = None
        if self.landed_state == LandedState.ON_GROUND and self._landed_since_s is not None:
            if now_s - self._landed_since_s >= self.disarm_delay_s:
                self._disarm("Disarmed after landing")

    def _failsafes(self, now_s: float, view: VehicleView) -> None:
        """Subclasses add their setpoint-loss behaviour."""


# PX4 modes whose mode_req_prevent_arming is set (ModeUtil/mode_requirements.cpp), and AUTO.TAKEOFF: a
# disarm does not return to these.
PREVENTS_ARMING = frozenset({"AUTO.RTL", "AUTO.LAND", "AUTO.PRECLAND", "AUTO.FOLLOW_TARGET", "POSCTL.ORBIT",
                             px4.TAKEOFF_MODE})


class Px4Autopilot(Autopilot):
    facts = PX4
    mission_family = PX4_MISSION_FAMILY

    _BEHAVIOURS = {px4.TAKEOFF_MODE: Behaviour.TAKEOFF, PX4.land_mode: Behaviour.LAND, PX4.rtl_mode: Behaviour.RTL,
                   PX4.external_mode: Behaviour.EXTERNAL, px4.FOLLOW_MODE: Behaviour.FOLLOW,
                   PX4_MISSION_FAMILY.mode: Behaviour.MISSION}

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._offboard_lost_s: float | None = None
        self._mode_after_disarm = self.mode
        self._goto_m: np.ndarray | None = None  # where AUTO.LOITER is flying to (a reposition), fleet ENU
        self._goto_speed_mps = 0.0
        self._follow: Px4FollowTarget | None = None  # AUTO.FOLLOW_TARGET's task, made anew at each entry

    def hear_target(self, fix: TargetFix, sender: int) -> None:
        if self._follow is not None:
            self._follow.hear(fix, responsiveness=self.params["FLW_TGT_RS"])

    def _follow_reference(self, now_s: float, view: VehicleView) -> FollowReference | None:
        assert self._follow is not None
        return self._follow.reference(now_s, self._tick_s, pos_enu_m=view.pos_m, home_up_m=float(self.home_enu_m[2]),
                                      params=px4_follow_params(self.params))

    @staticmethod
    def parameter_specs() -> list[ParamSpec]:
        return _common_specs(PX4, sysid_type=INT32, tilt_type=REAL32) + PX4_FOLLOW_SPECS + [
            ParamSpec(px4.OFFBOARD_LOSS_TIMEOUT.name, px4.OFFBOARD_LOSS_TIMEOUT.default, 0.1, 60.0,
                      doc="offboard setpoint loss timeout, s"),
            ParamSpec("SIM_OBL_LAND_T", 5.0, 0.0, 600.0, doc="SITL: hold after offboard loss, then land, s"),
            ParamSpec("COM_DISARM_LAND", 2.0, 0.0, 60.0, doc="disarm delay after landing, s"),
            ParamSpec("COM_DISARM_PRFLT", 10.0, 0.0, 60.0, doc="disarm delay when armed but not taking off, s"),
            ParamSpec("MIS_TAKEOFF_ALT", 2.5, 0.5, 1000.0, doc="default takeoff altitude above home, m"),
            ParamSpec(px4.TAKEOFF_SPEED.name, px4.TAKEOFF_SPEED.default, 0.1, 10.0, doc="takeoff climb speed, m/s"),
            ParamSpec("COM_SPOOLUP_TIME", 1.0, 0.0, 5.0, doc="motor spool-up before a takeoff climbs, s"),
            ParamSpec("MPC_TKO_RAMP_T", 3.0, 0.1, 1.0e3, doc="takeoff climb speed ramp-up time, s"),
            ParamSpec("MPC_LAND_SPEED", 0.7, 0.1, 5.0, doc="landing descent speed, m/s"),
            ParamSpec("MPC_XY_CRUISE", 5.0, 0.5, 20.0, doc="mission, reposition and RTL horizontal speed, m/s"),
            ParamSpec("RTL_RETURN_ALT", 30.0, 2.0, 500.0, doc="RTL altitude above home, m"),
            ParamSpec("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0,
                      doc="setpoint fence: max horizontal distance from home, m (0: off)"),
            ParamSpec("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0,
                      doc="setpoint fence: max height above home, m (0: off)"),
            # Stored with the firmware's defaults for a ground station that reads them; the simulated
            # vehicle flies the paper's backstepping loops (sitl_sim.control), which have none of these.
            ParamSpec("COM_OBL_RC_ACT", 0, 0, 7, INT32, doc="offboard loss action with RC (not flown here)"),
            ParamSpec("COM_RC_IN_MODE", 1, 0, 4, INT32, doc="manual control input source (no RC here)"),
            ParamSpec("NAV_DLL_ACT", 0, 0, 6, INT32, doc="data link loss action (0: off, as here)"),
            ParamSpec("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, doc="max horizontal velocity, m/s (not flown here)"),
            ParamSpec("MPC_ACC_HOR", 3.0, 2.0, 15.0, doc="horizontal acceleration of mission and reposition legs, m/s²"),
            ParamSpec("MPC_ACC_HOR_MAX", 5.0, 2.0, 15.0, doc="max horizontal acceleration, m/s² (not flown here)"),
            ParamSpec("MPC_JERK_AUTO", 4.0, 1.0, 80.0, doc="jerk limit (auto), m/s³ (not flown here)"),
            ParamSpec("MPC_JERK_MAX", 8.0, 0.5, 500.0, doc="max jerk, m/s³ (not flown here)"),
            ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, doc="max climb rate, m/s (not flown here)"),
        ] + PX4_MISSION_PARAMS

    def behaviour_of(self, mode: str) -> Behaviour:
        return self._BEHAVIOURS.get(mode, Behaviour.HOLD)

    def fence_limits_m(self) -> tuple[float, float]:
        horizontal, vertical = self.params["GF_MAX_HOR_DIST"], self.params["GF_MAX_VER_DIST"]
        return horizontal if horizontal > 0 else math.inf, vertical if vertical > 0 else math.inf

    def takeoff(self, param7: float, home_alt_amsl_m: float) -> int:
        """Commander takes NAV_TAKEOFF in any state (AUTO.TAKEOFF as the user's intention); Navigator's
        Takeoff::set_takeoff_position then climbs to param7 (AMSL; NaN: MIS_TAKEOFF_ALT above where the
        vehicle is), never down: below the vehicle it stays at its altitude. Disarmed, it waits in
        AUTO.TAKEOFF and climbs once armed."""
        if math.isnan(param7):
            height_m = self._height_m() + self.params["MIS_TAKEOFF_ALT"]
            self.say(mavlink.MAV_SEVERITY_INFO,
                     f"Using default takeoff altitude: {self.params['MIS_TAKEOFF_ALT']:.1f} m")
        elif math.isfinite(param7) and abs(param7 - home_alt_amsl_m) <= MAX_ABS_POSITION_M:
            height_m = param7 - home_alt_amsl_m
        else:  # a sanity bound of ours, as for setpoints: PX4 would climb to (or stay below) any number
            self.say(mavlink.MAV_SEVERITY_WARNING, "Takeoff denied: altitude out of range")
            return DENIED
        if height_m < self._height_m():
            self.say(mavlink.MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
            height_m = self._height_m()
        problem = self._takeoff_fence_problem(height_m)
        if problem is not None:
            self.say(mavlink.MAV_SEVERITY_WARNING, problem)
            return DENIED
        self._takeoff_alt_m = height_m
        self._enter(px4.TAKEOFF_MODE)
        if self.armed:
            self._start_takeoff()
        return ACCEPTED

    def reposition(self, goal_m: np.ndarray, speed_mps: float | None, *, change_mode: bool) -> int:
        """Commander's VEHICLE_CMD_DO_REPOSITION: only with the CHANGE_MODE flag (else UNSUPPORTED), a
        switch to AUTO.LOITER; Navigator then flies to the point at ``speed_mps`` (None: MPC_XY_CRUISE)
        and holds there. Disarmed it only changes the mode."""
        if not change_mode:
            return UNSUPPORTED
        result = self.set_mode(px4.LOITER_MODE)
        if result == ACCEPTED and self.armed:
            self._goto_m = np.asarray(goal_m, float).copy()
            self._goto_speed_mps = speed_mps if speed_mps is not None else self.rtl_speed_mps
        return result

    def unknown_mode_result(self, params: tuple[float, ...]) -> int:
        # Commander's DO_SET_MODE: an unknown AUTO sub mode is denied; an unknown main mode selects no
        # mode, and "no change" is ACCEPTED.
        main, sub = params[1], params[2]
        if main == modes.PX4_MAIN_MODES["AUTO"] and sub > 0:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, "Unsupported auto mode")
            return TEMPORARILY_REJECTED
        self.say(mavlink.MAV_SEVERITY_CRITICAL, "Unsupported main mode")
        return ACCEPTED

    def arm(self, arm: bool, *, force: bool) -> int:
        result = super().arm(arm, force=force)
        if arm and result == ACCEPTED and self.behaviour is Behaviour.TAKEOFF and \
                self.landed_state == LandedState.ON_GROUND:
            self._start_takeoff()  # armed in AUTO.TAKEOFF: the takeoff it was given goes ahead
        return result

    def _takeoff_done(self, view: VehicleView) -> None:
        if self.landed_state == LandedState.ON_GROUND:
            return  # Navigator completes a takeoff only once airborne: a takeoff to here waits in AUTO.TAKEOFF
        super()._takeoff_done(view)
        self._enter(px4.LOITER_MODE)

    def mode_change_problem(self, mode: str) -> str | None:
        # UserModeIntention::change takes any mode while disarmed, and armed only one that can run.
        silence_s = self._now_s - self._last_setpoint_s
        if mode == PX4.external_mode and self.armed and silence_s > self.params[px4.OFFBOARD_LOSS_TIMEOUT.name]:
            return "Offboard denied: no setpoint stream"
        return None

    def set_mode(self, mode: str) -> int:
        if mode == px4.TAKEOFF_MODE:
            return self.takeoff(math.nan, 0.0)  # AUTO.TAKEOFF by itself: MIS_TAKEOFF_ALT above here
        result = super().set_mode(mode)
        if result == ACCEPTED and mode not in PREVENTS_ARMING:
            self._mode_after_disarm = mode
        return result

    def _disarm(self, why: str) -> None:
        super()._disarm(why)
        # UserModeIntention::onDisarm: back to the last mode the user chose that allows arming.
        self.mode = self._mode_after_disarm
        self.behaviour = self.behaviour_of(self.mode)

    def _enter(self, mode: str) -> None:
        keep = self.target if mode == PX4.external_mode else None
        # Hold in the middle of a takeoff climb goes on to the takeoff altitude: the takeoff is not cut short.
        climbing = (mode == px4.LOITER_MODE and self.armed and self.behaviour is Behaviour.TAKEOFF
                    and self._view is not None
                    and abs(self._hold_xy_at(self._takeoff_alt_m)[2] - self._view.pos_m[2]) > TAKEOFF_DONE_TOLERANCE_M)
        takeoff_goal = self._hold_xy_at(self._takeoff_alt_m) if climbing else None
        super()._enter(mode)
        self._goto_m, self._goto_speed_mps = takeoff_goal, self.takeoff_speed_mps
        self._follow = Px4FollowTarget() if mode == px4.FOLLOW_MODE else None
        if mode == PX4.external_mode:
            self.target = keep  # PX4 flies the stream it already has

    def _reference(self, now_s: float, view: VehicleView) -> ReferenceRow:
        if self._goto_m is not None and self.behaviour is Behaviour.HOLD:
            return self._goto_reference(view)
        if self.behaviour is Behaviour.EXTERNAL and self.target is not None and self.landed_state == LandedState.ON_GROUND:
            # PX4 takes off straight from OFFBOARD when the setpoint is above the ground.
            goal_z = self.target.pos_m[2] if self.target.pos_m is not None else None
            climbing = self.target.vel_mps is not None and self.target.vel_mps[2] > 0.1
            if (goal_z is not None and goal_z > view.pos_m[2] + 0.5) or climbing:
                self.landed_state = LandedState.TAKEOFF
        if self.landed_state == LandedState.TAKEOFF and self.behaviour is Behaviour.EXTERNAL:
            if view.pos_m[2] - self.home_enu_m[2] > 0.5:
                self.landed_state = LandedState.IN_AIR
            return self._target_reference(view)
        return super()._reference(now_s, view)

    def _goto_reference(self, view: VehicleView) -> ReferenceRow:
        """AUTO.LOITER flying to a reposition's point (or a takeoff's altitude), then holding there."""
        assert self._goto_m is not None
        if self.landed_state in (LandedState.ON_GROUND, LandedState.TAKEOFF):
            if self._goto_m[2] <= view.pos_m[2] + TAKEOFF_DONE_TOLERANCE_M:
                self._goto_m = None  # a point at or below the ground: it stays where it is
                return super()._reference(self._now_s, view)
            self.landed_state = LandedState.TAKEOFF if view.on_ground else LandedState.IN_AIR
        row = self._carrot_towards(self._goto_m, self._goto_speed_mps, self._tick_s, self.params["MPC_ACC_HOR"])
        if np.array_equal(self._carrot_m, self._goto_m):
            self._hold_m, self._goto_m = self._goto_m, None
        return row

    @property
    def takeoff_speed_mps(self) -> float:
        return self.params[px4.TAKEOFF_SPEED.name]

    @property
    def spool_up_s(self) -> float:
        return self.params["COM_SPOOLUP_TIME"]

    @property
    def takeoff_accel_mps2(self) -> float:
        # FlightTaskAuto's takeoff ramps the climb speed up to MPC_TKO_SPEED over MPC_TKO_RAMP_T.
        return self.params[px4.TAKEOFF_SPEED.name] / self.params["MPC_TKO_RAMP_T"]

    @property
    def land_speed_mps(self) -> float:
        return self.params["MPC_LAND_SPEED"]

    @property
    def rtl_speed_mps(self) -> float:
        return self.params["MPC_XY_CRUISE"]

    @property
    def rtl_alt_m(self) -> float:
        return self.params["RTL_RETURN_ALT"]

    @property
    def disarm_delay_s(self) -> float:
        return self.params["COM_DISARM_LAND" if self._has_flown else "COM_DISARM_PRFLT"]

    def _failsafes_quiet(self, now_s: float) -> bool:
        return self._offboard_lost_s is None and self.mode == PX4.external_mode \
            and not now_s - self._last_setpoint_s > self.params[px4.OFFBOARD_LOSS_TIMEOUT.name]

    def _failsafes(self, now_s: float, view: VehicleView) -> None:
        if not self.armed:
            return
        silence = now_s - self._last_setpoint_s
        if self.mode == PX4.external_mode and silence > self.params[px4.OFFBOARD_LOSS_TIMEOUT.name]:
            self._enter(px4.LOITER_MODE)
            self._offboard_lost_s = now_s
            self.say(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: offboard lost, holding")
        lost_at = self._offboard_lost_s
        if lost_at is not None:
            if self.mode != px4.LOITER_MODE:
                self._offboard_lost_s = None
            elif now_s - lost_at > self.params["SIM_OBL_LAND_T"]:
                self._offboard_lost_s = None
                self._enter("AUTO.LAND")
                self.say(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: landing")


class ArduCopterAutopilot(Autopilot):
    facts = ARDUCOPTER
    mission_family = COPTER_MISSION_FAMILY

    _BEHAVIOURS = {ARDUCOPTER.external_mode: Behaviour.EXTERNAL, ARDUCOPTER.land_mode: Behaviour.LAND,
                   ARDUCOPTER.rtl_mode: Behaviour.RTL, "SMART_RTL": Behaviour.RTL,
                   ardupilot.FOLLOW_MODE: Behaviour.FOLLOW, COPTER_MISSION_FAMILY.mode: Behaviour.MISSION}
    _ARMABLE = frozenset({"STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "POSHOLD", "ACRO", "SPORT", "DRIFT",
                          "BRAKE", "AUTO"})
    _NEEDS_POSITION = frozenset({"AUTO", "GUIDED", "LOITER", "RTL", "CIRCLE", "DRIFT", "POSHOLD", "BRAKE",
                                 "THROW", "SMART_RTL", "FOLLOW", "ZIGZAG", "AUTO_RTL"})
    # FS_GCS_ENABLE -> the mode its action flies here (ArduCopter defines.h FS_GCS_*): 1 RTL, 2 RTL
    # (deprecated "continue mission"), 3 SmartRTL or RTL, 4 SmartRTL or land, 5 land, 6 auto
    # DO_LAND_START or RTL (no mission here: RTL), 7 brake or land. SMART_RTL flies as RTL here.
    _FS_GCS_MODES = {1: "RTL", 2: "RTL", 3: "SMART_RTL", 4: "SMART_RTL", 5: "LAND", 6: "RTL", 7: "BRAKE"}

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._gcs_seen_s: float | None = None
        self.gcs_failsafe = False
        self._follow = ArduFollow()  # AP_Follow: one for the vehicle's life, listening in every mode

    def hear_target(self, fix: TargetFix, sender: int) -> None:
        sysid = self._follow.hear(fix, sender=sender, own_sysid=self.system_id, params=ardu_follow_params(self.params))
        if sysid is not None:
            self.params.set("FOLL_SYSID", sysid)

    def _follow_reference(self, now_s: float, view: VehicleView) -> FollowReference | None:
        params = ardu_follow_params(self.params)
        offsets = self._follow.offsets_to_set(now_s, pos_enu_m=view.pos_m, params=params)
        if offsets is not None:
            for name, value in zip(ARDU_OFFSET_PARAMS, offsets):
                self.params.set(name, value)
            params = ardu_follow_params(self.params)
        return self._follow.reference(now_s, self._tick_s, pos_enu_m=view.pos_m, yaw_rad=view.yaw_rad, params=params)

    def set_mode(self, mode: str) -> int:
        if mode == ardupilot.FOLLOW_MODE and not self.params["FOLL_ENABLE"]:
            # ModeFollow::init, then Copter::set_mode's notice; the mode stays.
            self.say(mavlink.MAV_SEVERITY_WARNING, "Set FOLL_ENABLE = 1")
            self.say(mavlink.MAV_SEVERITY_WARNING, f"Mode change to {mode} failed: init failed")
            return ARDUCOPTER.refused_result
        return super().set_mode(mode)

    def _enter(self, mode: str) -> None:
        if self.mode == ardupilot.FOLLOW_MODE and self._follow.offsets_to_clear():
            for name in ARDU_OFFSET_PARAMS:  # ModeFollow::exit: offsets it set itself go back to zero
                self.params.set(name, 0.0)
        super()._enter(mode)
        if mode == ardupilot.FOLLOW_MODE:
            self._follow.enter()

    @staticmethod
    def parameter_specs() -> list[ParamSpec]:
        return _common_specs(ARDUCOPTER, sysid_type=INT16, tilt_type=INT16) + ARDU_FOLLOW_SPECS + [
            ParamSpec(ardupilot.GUIDED_TIMEOUT.name, ardupilot.GUIDED_TIMEOUT.default, 0.1, 5.0,
                      doc="guided velocity/accel target timeout, s"),
            ParamSpec("DISARM_DELAY", 10.0, 0.0, 127.0, INT8, doc="disarm delay after landing, s"),
            ParamSpec("PILOT_TKOFF_ALT", 250.0, 0.0, 100000.0, doc="takeoff altitude when param7 is NaN, cm"),
            ParamSpec("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, doc="climb speed, cm/s"),
            ParamSpec("MOT_SPOOL_TIME", 0.5, 0.05, 2.0, doc="motor spool-up before a takeoff climbs, s"),
            ParamSpec("WPNAV_ACCEL_Z", 100.0, 50.0, 500.0, doc="takeoff climb acceleration, cm/s²"),
            ParamSpec("LAND_SPEED", 50.0, 30.0, 200.0, doc="final descent speed, cm/s"),
            ParamSpec("WPNAV_SPEED", 1000.0, 20.0, 2000.0, doc="mission and RTL horizontal speed, cm/s"),
            # Stored with the firmware's defaults for a ground station that reads them; the simulated
            # vehicle flies the paper's backstepping loops (sitl_sim.control), which have none of these.
            ParamSpec("WPNAV_ACCEL", 250.0, 50.0, 500.0, doc="horizontal acceleration of mission legs, cm/s²"),
            ParamSpec("PSC_JERK_XY", 5.0, 1.0, 20.0, doc="horizontal jerk limit, m/s³ (not flown here)"),
            ParamSpec("PSC_JERK_Z", 5.0, 5.0, 50.0, doc="vertical jerk limit, m/s³ (not flown here)"),
            ParamSpec("PSC_POSXY_P", 1.0, 0.5, 2.0, doc="horizontal position P gain, 1/s (not flown here: BS_LAMBDA3..6)"),
            ParamSpec("RTL_ALT", 1500.0, 200.0, 300000.0, INT32, doc="RTL altitude above home, cm"),
            ParamSpec("SR0_EXT_STAT", 0.0, 0.0, 50.0, INT16, doc="SYS_STATUS, GPS_RAW_INT, ... rate, Hz"),
            ParamSpec("SR0_POSITION", 0.0, 0.0, 50.0, INT16, doc="GLOBAL/LOCAL_POSITION rate, Hz"),
            ParamSpec("SR0_EXTRA1", 0.0, 0.0, 50.0, INT16, doc="ATTITUDE rate, Hz"),
            ParamSpec("SR0_EXTRA3", 0.0, 0.0, 50.0, INT16, doc="SYSTEM_TIME, BATTERY_STATUS rate, Hz"),
            # Stock ArduCopter defaults FS_GCS_ENABLE to 0; 5 here, see the module docstring.
            ParamSpec("FS_GCS_ENABLE", ardupilot.GCS_FAILSAFE_ACTION.default, 0, 7, INT8,
                      doc="GCS failsafe: 0 off, 1 RTL, 2 RTL, 3 SmartRTL/RTL, 4 SmartRTL/land, 5 land, 6 RTL, "
                          "7 brake"),
            ParamSpec(ardupilot.GCS_FAILSAFE_TIMEOUT.name, ardupilot.GCS_FAILSAFE_TIMEOUT.default, 2.0, 120.0,
                      doc="GCS heartbeat loss before the GCS failsafe, s"),
            ParamSpec(ardupilot.GCS_SYSID.name, ardupilot.GCS_SYSID.default, 1, 255, INT16,
                      doc="system id of the GCS whose heartbeat counts"),
            ParamSpec("FENCE_ENABLE", 0, 0, 1, INT8, doc="setpoint fence: 0 off, 1 on"),
            ParamSpec("FENCE_RADIUS", 150.0, 30.0, 10000.0,
                      doc="setpoint fence: max horizontal distance from home, m"),
            ParamSpec("FENCE_ALT_MAX", 100.0, 10.0, 1000.0,
                      doc="setpoint fence: max height above home, m"),
        ] + COPTER_MISSION_PARAMS

    def behaviour_of(self, mode: str) -> Behaviour:
        return self._BEHAVIOURS.get(mode, Behaviour.HOLD)

    def fence_limits_m(self) -> tuple[float, float]:
        if not self.params["FENCE_ENABLE"]:
            return math.inf, math.inf
        return self.params["FENCE_RADIUS"], self.params["FENCE_ALT_MAX"]

    def heard_heartbeat(self, system_id: int) -> None:
        # GCS_MAVLINK::handle_heartbeat: only the system id counts, whatever the sender's MAV_TYPE.
        if system_id == self.params[ardupilot.GCS_SYSID.name]:
            self._gcs_seen_s = self._now_s

    def prearm_ok(self, now_s: float) -> bool:
        # AP_Arming checks the current mode: one that needs a position (Mode::requires_GPS) waits for the
        # EKF to use GPS, the others only for the pre-arm bit's checks (ArduCopter "sets the pre-arm bit for
        # the current mode only").
        if self.mode in self._NEEDS_POSITION:
            return self.boot.armable(now_s)
        return self.boot.prearm_healthy(now_s)

    def takeoff(self, param7: float, home_alt_amsl_m: float) -> int:
        """GUIDED only, armed and landed; param7 is the height above home (NaN: PILOT_TKOFF_ALT)."""
        altitude_m = self.params["PILOT_TKOFF_ALT"] / 100.0 if math.isnan(param7) else param7
        if not (math.isfinite(altitude_m) and 0.5 <= altitude_m <= 1000.0):
            self.say(mavlink.MAV_SEVERITY_WARNING, "Takeoff denied: altitude out of range")
            return DENIED
        problem = self._takeoff_fence_problem(altitude_m)
        if problem is not None:
            self.say(mavlink.MAV_SEVERITY_WARNING, problem)
            return DENIED
        if self.mode != ARDUCOPTER.external_mode:
            problem = "Takeoff failed: not in GUIDED"
        elif not self.armed:
            problem = "Takeoff failed: disarmed"
        elif self.landed_state != LandedState.ON_GROUND:
            problem = "Takeoff failed: already flying"
        if problem is not None:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, problem)
            return ARDUCOPTER.refused_result
        self._takeoff_alt_m = altitude_m
        self._start_takeoff()
        return ACCEPTED

    def reposition(self, goal_m: np.ndarray, speed_mps: float | None, *, change_mode: bool) -> int:
        """GCS_MAVLINK_Copter::handle_command_int_do_reposition: outside GUIDED only with the CHANGE_MODE
        flag (else DENIED), which switches to GUIDED; the point becomes the guided destination, flown as
        a position target (FAILED if it is refused, e.g. on the ground). The speed is not read."""
        if self.mode != ARDUCOPTER.external_mode:
            if not change_mode:
                return DENIED
            if self.set_mode(ARDUCOPTER.external_mode) != ACCEPTED:
                return ARDUCOPTER.refused_result
        return ACCEPTED if self.offer_target(Target(pos_m=np.asarray(goal_m, float).copy())) \
            else ARDUCOPTER.refused_result

    def unknown_mode_result(self, params: tuple[float, ...]) -> int:
        # GCS_MAVLINK::_set_mode_common: Copter::set_mode fails (notify_no_such_mode): MAV_RESULT_FAILED.
        number = params[1]
        self.say(mavlink.MAV_SEVERITY_WARNING, f"No such mode {int(number)}" if math.isfinite(number)
                 else "No such mode")
        return ARDUCOPTER.refused_result

    def arm(self, arm: bool, *, force: bool) -> int:
        if arm and not self.armed and not force and self.mode not in self._ARMABLE:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
            return ARDUCOPTER.refused_result
        return super().arm(arm, force=force)

    def target_problem(self) -> str | None:
        if self.mode != ARDUCOPTER.external_mode:
            return "not in GUIDED"
        if self.landed_state in (LandedState.ON_GROUND, LandedState.TAKEOFF):
            return "not airborne"
        return None

    @property
    def takeoff_speed_mps(self) -> float:
        return self.params["WPNAV_SPEED_UP"] / 100.0

    @property
    def spool_up_s(self) -> float:
        return self.params["MOT_SPOOL_TIME"]

    @property
    def takeoff_accel_mps2(self) -> float:
        return self.params["WPNAV_ACCEL_Z"] / 100.0

    @property
    def land_speed_mps(self) -> float:
        return self.params["LAND_SPEED"] / 100.0

    @property
    def rtl_speed_mps(self) -> float:
        return self.params["WPNAV_SPEED"] / 100.0

    @property
    def rtl_alt_m(self) -> float:
        return self.params["RTL_ALT"] / 100.0

    @property
    def disarm_delay_s(self) -> float:
        return self.params["DISARM_DELAY"]

    def _failsafes_quiet(self, now_s: float) -> bool:
        t = self.target
        if t is not None and (t.vel_mps is not None or t.acc_mps2 is not None) \
                and now_s - self.target_received_s > self.params[ardupilot.GUIDED_TIMEOUT.name]:
            return False
        if self._gcs_seen_s is None or int(self.params["FS_GCS_ENABLE"]) == 0:
            return True
        lost = now_s - self._gcs_seen_s > self.params[ardupilot.GCS_FAILSAFE_TIMEOUT.name]
        return lost == self.gcs_failsafe  # neither raised nor cleared

    def _failsafes(self, now_s: float, view: VehicleView) -> None:
        self._gcs_failsafe(now_s)
        t = self.target
        if t is None or (t.vel_mps is None and t.acc_mps2 is None):
            return
        if now_s - self.target_received_s > self.params[ardupilot.GUIDED_TIMEOUT.name]:
            # ArduCopter zeroes the velocity and acceleration of a target that is not refreshed
            # (ModeGuided: "stop rotating if no updates received within timeout") and holds its position.
            self.target = Target(pos_m=t.pos_m if t.pos_m is not None else view.pos_m.copy(), yaw_rad=t.yaw_rad)
            self.say(mavlink.MAV_SEVERITY_WARNING, "Guided target timed out: stopping")

    def _gcs_failsafe(self, now_s: float) -> None:
        """Copter::failsafe_gcs_check and failsafe_gcs_on_event, on sim time."""
        action = int(self.params["FS_GCS_ENABLE"])
        if action == 0 or self._gcs_seen_s is None:
            return
        lost = now_s - self._gcs_seen_s > self.params[ardupilot.GCS_FAILSAFE_TIMEOUT.name]
        if not lost:
            if self.gcs_failsafe:
                self.gcs_failsafe = False
                self.say(mavlink.MAV_SEVERITY_WARNING, "GCS Failsafe Cleared")
            return
        if self.gcs_failsafe:
            return
        self.gcs_failsafe = True
        if not self.armed or self.behaviour is Behaviour.LAND:
            self.say(mavlink.MAV_SEVERITY_WARNING, "GCS Failsafe")
        elif self.landed_state == LandedState.ON_GROUND:
            self.say(mavlink.MAV_SEVERITY_WARNING, "GCS Failsafe - Disarming")
            self._disarm("Disarmed")
        else:
            self.say(mavlink.MAV_SEVERITY_WARNING, "GCS Failsafe")
            mode = self._FS_GCS_MODES[action]
            self._enter(mode)
            if mode == ARDUCOPTER.land_mode:
                self._land_pause_until_s = now_s + FAILSAFE_LAND_PAUSE_S


AUTOPILOTS: dict[str, type[Autopilot]] = {cls.facts.name: cls for cls in (Px4Autopilot, ArduCopterAutopilot)}


def make_autopilot(family: str, *, system_id: int, home_enu_m: np.ndarray, boot: str = "instant") -> Autopilot:
    """A fresh autopilot of ``family`` ("px4" or "ardupilot") with its default parameters, booting as
    ``boot`` says (:mod:`sitl_sim.boot`: "short", "firmware" or, by default, "instant")."""
    try:
        cls = AUTOPILOTS[family]
    except KeyError:
        raise ValueError(f"unknown autopilot {family!r}; choose from {', '.join(AUTOPILOTS)}") from None
    table = ParameterTable(cls.parameter_specs())
    table.set(cls.facts.sysid_param, system_id)
    return cls(system_id=system_id, home_enu_m=home_enu_m, params=table, boot=make_boot(family, boot))


__all__ = ["Autopilot", "Px4Autopilot", "ArduCopterAutopilot", "Behaviour", "LandedState", "Target",
           "VehicleView", "ReferenceRow", "make_autopilot"]
