"""The autopilot's mission, geofence and rally behaviour: AUTO.MISSION on PX4, AUTO on ArduCopter.

:class:`MissionFlight` is mixed into :class:`sitl_sim.autopilot.Autopilot`; each family names
its mission mode, its rules (:class:`sitl_sim.mission_runner.MissionRules` from its
parameters) and its geofence reading in a :class:`MissionFamily`. The items come from the
vehicle's :class:`sitl_sim.mission_server.MissionServer`, which the endpoint attaches; what
is reached goes back to it as MISSION_ITEM_REACHED and MISSION_CURRENT.

As the firmware does it:

* PX4 (Navigator, Commander): AUTO.MISSION resumes at the current item; started on the ground
  (armed) without a NAV_TAKEOFF first it climbs to MIS_TAKEOFF_ALT, then flies; a
  NAV_RETURN_TO_LAUNCH item switches to AUTO.RTL; at the end it holds where it is (a landed
  mission disarms as any landing does). MAV_CMD_MISSION_START (param1: the first item) needs a
  mission, switches to AUTO.MISSION and arms. Pause: AUTO.LOITER; resume: AUTO.MISSION.
* ArduCopter (ModeAuto, AP_Mission): AUTO is refused without a mission, and on the ground armed
  unless its first navigation item is a NAV_TAKEOFF ("Auto: Missing Takeoff Cmd"); on the ground
  the takeoff waits for MAV_CMD_MISSION_START (the GCS's stand-in for raising the throttle: it
  sets auto_armed), which also switches to AUTO. RTL items fly inside AUTO; at the end it loiters
  in AUTO, or disarms if landed (ModeAuto::exit_mission). A completed mission restarts from its
  first item when AUTO is entered again (AP_Mission::resume). Pause: BRAKE or LOITER.

Geofence (the protocol's polygons and circles, beside the parameter fence of ``fence_limits_m``):
PX4 enforces an uploaded fence whenever armed and airborne, inside any inclusion zone, with
GF_ACTION (2: hold in AUTO.LOITER) and GF_PREDICT (off by default; on, the breach is tested
at the braking point, MPC_ACC_HOR); ArduCopter with FENCE_ENABLE 1 and FENCE_TYPE's polygon bit (4), inside
every inclusion zone, with FENCE_ACTION (1: RTL), and refuses GUIDED destinations outside it;
PX4 refuses a reposition outside it (Navigator), not offboard setpoints.

Rally points: RTL flies to the closest of home and the rally points (PX4 RTL_TYPE 0;
ArduCopter AP_Rally with RALLY_INCL_HOME and RALLY_LIMIT_KM) and lands there.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from protocol.dialect import mavlink as M
from protocol.mission import FENCE, MISSION, RALLY
from sitl_sim.geofence import Fence, FenceError, braking_point_en_m, fence_from_items
from sitl_sim.mission_runner import (ItemPosition, LegKind, MissionRules, MissionRunner, first_nav_command)
from sitl_sim.mission_server import MissionServer
from sitl_sim.param_table import INT8, INT32, ParameterTable, ParamSpec

ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
FAILED = M.MAV_RESULT_FAILED
IN_MISSION_MODE = 1  # MISSION_CURRENT.mission_mode: the vehicle is in a mode that flies the mission


@dataclass(frozen=True, kw_only=True)
class MissionFamily:
    """What one family's mission behaviour needs from its parameters and its modes.

    Attributes:
        mode: the mission mode's name.
        rules: the runner's rules from the parameters.
        accel_mps2: the horizontal acceleration a leg's reference speeds up and slows down at.
        rtl_item_changes_mode: a NAV_RETURN_TO_LAUNCH item switches to the RTL mode (PX4) rather
            than flying inside the mission mode (ArduCopter).
        needs_mission_start: on the ground, the mission waits for MAV_CMD_MISSION_START (ArduCopter's
            auto_armed).
        arms_on_start: MAV_CMD_MISSION_START also arms (PX4's Commander).
        fence_enabled: whether an uploaded fence is enforced, from the parameters.
        fence_inclusion_union: inside any inclusion zone will do (PX4); else every one (ArduPilot).
        fence_refuses_setpoints: position setpoints outside the fence are refused (ArduCopter's
            check_destination_within_fence); else only repositions are (PX4's Navigator), and an
            offboard vehicle flown out breaches.
        fence_action_mode: the mode a breach switches to, from the parameters (None: only said).
        fence_braking_accel_mps2: the breach is tested at the braking point at this deceleration
            (PX4 GF_PREDICT); None: at the vehicle.
        rally_point: the RTL destination among home and the rally points (fleet ENU, m).
        restarts: entering the mission mode starts the mission from its first item (ArduCopter
            MIS_RESTART 1); else it resumes at the current one.
    """

    mode: str
    rules: Callable[[ParameterTable], MissionRules]
    accel_mps2: Callable[[ParameterTable], float]
    rtl_item_changes_mode: bool
    needs_mission_start: bool
    arms_on_start: bool
    fence_enabled: Callable[[ParameterTable], bool]
    fence_inclusion_union: bool
    fence_refuses_setpoints: bool
    fence_action_mode: Callable[[ParameterTable], str | None]
    fence_braking_accel_mps2: Callable[[ParameterTable], float | None]
    rally_point: Callable[[ParameterTable, np.ndarray, np.ndarray, list[np.ndarray]], np.ndarray]
    restarts: Callable[[ParameterTable], bool]


def closest_point(here_m: np.ndarray, points: list[np.ndarray]) -> np.ndarray:
    """The point of ``points`` closest to ``here_m`` horizontally."""
    return min(points, key=lambda p: math.hypot(p[0] - here_m[0], p[1] - here_m[1]))


def _px4_rally(params: ParameterTable, here_m: np.ndarray, home_m: np.ndarray, rally_m: list[np.ndarray]) -> np.ndarray:
    # RTL_TYPE 0: the closest safe landing point, home or a rally point.
    return closest_point(here_m, [home_m, *rally_m]) if params["RTL_TYPE"] == 0 else home_m


def _copter_rally(params: ParameterTable, here_m: np.ndarray, home_m: np.ndarray,
                  rally_m: list[np.ndarray]) -> np.ndarray:
    # AP_Rally::calc_best_rally_or_home_location: the nearest rally point, unless every one is beyond
    # RALLY_LIMIT_KM of the vehicle, or (RALLY_INCL_HOME) home is nearer.
    if not rally_m:
        return home_m
    nearest = closest_point(here_m, rally_m)
    distance_m = math.hypot(nearest[0] - here_m[0], nearest[1] - here_m[1])
    limit_km = params["RALLY_LIMIT_KM"]
    if limit_km > 0 and distance_m > limit_km * 1000.0:
        return home_m
    if params["RALLY_INCL_HOME"] and math.hypot(home_m[0] - here_m[0], home_m[1] - here_m[1]) <= distance_m:
        return home_m
    return nearest


_PX4_FENCE_MODES = {2: "AUTO.LOITER", 3: "AUTO.RTL", 5: "AUTO.LAND"}
_COPTER_FENCE_MODES = {1: "RTL", 2: "LAND", 3: "SMART_RTL", 4: "BRAKE", 5: "SMART_RTL"}

PX4_MISSION_FAMILY = MissionFamily(
    mode="AUTO.MISSION",
    rules=lambda p: MissionRules(first_seq=0, acceptance_radius_m=p["NAV_ACC_RAD"], item_radius_counts=True,
                                 alt_acceptance_m=p["NAV_MC_ALT_RAD"], cruise_speed_mps=p["MPC_XY_CRUISE"],
                                 ground_takeoff_alt_m=p["MIS_TAKEOFF_ALT"], hold_at_last_point=True),
    accel_mps2=lambda p: p["MPC_ACC_HOR"],
    rtl_item_changes_mode=True,
    needs_mission_start=False,
    arms_on_start=True,
    fence_enabled=lambda p: True,
    fence_inclusion_union=True,
    fence_refuses_setpoints=False,
    fence_action_mode=lambda p: _PX4_FENCE_MODES.get(int(p["GF_ACTION"])),
    fence_braking_accel_mps2=lambda p: p["MPC_ACC_HOR"] if p["GF_PREDICT"] else None,
    rally_point=_px4_rally,
    restarts=lambda p: False,
)
COPTER_MISSION_FAMILY = MissionFamily(
    mode="AUTO",
    rules=lambda p: MissionRules(first_seq=1, acceptance_radius_m=p["WPNAV_RADIUS"] / 100.0,
                                 item_radius_counts=False, alt_acceptance_m=None,
                                 cruise_speed_mps=p["WPNAV_SPEED"] / 100.0, ground_takeoff_alt_m=None,
                                 hold_at_last_point=False),
    accel_mps2=lambda p: p["WPNAV_ACCEL"] / 100.0,
    rtl_item_changes_mode=False,
    needs_mission_start=True,
    arms_on_start=False,
    fence_enabled=lambda p: bool(p["FENCE_ENABLE"]) and bool(int(p["FENCE_TYPE"]) & 4),
    fence_inclusion_union=False,
    fence_refuses_setpoints=True,
    fence_action_mode=lambda p: _COPTER_FENCE_MODES.get(int(p["FENCE_ACTION"])),
    fence_braking_accel_mps2=lambda p: None,
    rally_point=_copter_rally,
    restarts=lambda p: bool(p["MIS_RESTART"]),
)

PX4_MISSION_PARAMS = [
    ParamSpec("NAV_ACC_RAD", 2.0, 0.05, 200.0, doc="waypoint acceptance radius, m (rc.mc_defaults: 2)"),
    ParamSpec("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0, doc="waypoint altitude acceptance (multicopter), m"),
    ParamSpec("GF_ACTION", 2, 0, 5, INT32, doc="geofence breach: 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land"),
    ParamSpec("GF_PREDICT", 0, 0, 1, INT32, doc="geofence: predict the breach at the braking point"),
    ParamSpec("RTL_TYPE", 0, 0, 3, INT32, doc="RTL destination: 0 the closest of home and the rally points"),
]
"""PX4's mission, geofence and rally parameters, with the defaults the PX4 SIH quadrotor of ../shared/peers reads back."""
COPTER_MISSION_PARAMS = [
    ParamSpec("WPNAV_RADIUS", 200.0, 5.0, 1000.0, doc="waypoint radius, cm"),
    ParamSpec("MIS_RESTART", 0, 0, 1, INT8, doc="0: AUTO resumes the mission, 1: restarts it"),
    ParamSpec("FENCE_TYPE", 7, 0, 15, INT8, doc="fence types: 1 max altitude, 2 circle, 4 polygon, 8 min altitude"),
    ParamSpec("FENCE_ACTION", 1, 0, 7, INT8, doc="fence breach: 0 report, 1 RTL or land, 2 land, 3 SmartRTL, "
                                                 "4 brake, 5 SmartRTL or land"),
    ParamSpec("FENCE_MARGIN", 2.0, 1.0, 10.0, doc="fence margin, m"),
    ParamSpec("RALLY_INCL_HOME", 1, 0, 1, INT8, doc="RTL: home counts as a rally point"),
    ParamSpec("RALLY_LIMIT_KM", 0.3, 0.0, 1000.0, doc="RTL: rally points beyond this are passed over for home, km"),
]
"""ArduCopter's mission, fence and rally parameters (names and defaults of ArduCopter 4.7)."""


class MissionFlight:
    """Mixin of :class:`sitl_sim.autopilot.Autopilot`: flying the mission, the fence, rally points."""

    mission_family: ClassVar[MissionFamily]

    _mission_store: MissionServer | None = None
    _mission_position: ItemPosition | None = None
    _runner: MissionRunner | None = None
    _runner_revision = -1
    _published_seq = -1
    _auto_armed = False
    _fence_cache: tuple[int, Fence] | None = None
    _fence_breached = False
    _mission_landing = False  # the landing leg's descent has begun
    _mission_spooling = False  # a mission takeoff from the ground is spooling up

    def attach_mission(self, store: MissionServer, position: ItemPosition) -> None:
        """Fly the items of ``store``, placed in the fleet frame by ``position``."""
        self._mission_store, self._mission_position = store, position

    # ----- starting -----
    def mission_mode_problem(self) -> str | None:
        """Why the mission mode cannot be entered now (ArduCopter's ModeAuto::init), or None."""
        family, store = self.mission_family, self._mission_store
        if family.needs_mission_start:
            items = store.items[MISSION] if store is not None else []
            if len(items) <= 1:
                return "Mode change to AUTO failed: no mission"
            if self.armed and self.landed_state == ap.LandedState.ON_GROUND and \
                    first_nav_command(items, 1) != M.MAV_CMD_NAV_TAKEOFF:
                return "Auto: Missing Takeoff Cmd"
        return None

    def start_mission(self, first_item: float) -> int:
        """MAV_CMD_MISSION_START: its MAV_RESULT."""
        family, store = self.mission_family, self._mission_store
        if store is None or not store.items[MISSION] or (family.needs_mission_start and len(store.items[MISSION]) <= 1):
            self.say(M.MAV_SEVERITY_CRITICAL, "Mission start denied! No valid mission")
            return DENIED if family.arms_on_start else FAILED
        if family.arms_on_start:  # PX4's Commander: param1 the first item (-1: the current one)
            if not (math.isfinite(first_item) and -1 <= first_item < len(store.items[MISSION])):
                return DENIED
            if first_item >= 0:
                store.current_seq = int(first_item)
        result = self.set_mode(family.mode)
        if result != ACCEPTED:
            return result if family.arms_on_start else FAILED
        self._auto_armed = True
        if family.arms_on_start and not self.armed:
            return self.arm(True, force=False)
        return ACCEPTED

    def _mission_entered(self) -> None:
        """The mission mode was entered: resume at the current item (a new upload starts afresh)."""
        store = self._mission_store
        if store is None:
            self._runner = None
            return
        family = self.mission_family
        runner = self._runner
        finished = runner is not None and runner.finished and self._runner_revision == store.revision
        if finished and family.needs_mission_start:  # AP_Mission::resume restarts a completed mission
            store.current_seq = 0
            finished = False
        if finished:
            return
        if family.restarts(self.params):
            store.current_seq = 0
        self._runner = MissionRunner(store.items[MISSION], rules=family.rules(self.params),
                                     position=self._mission_position, home_m=self.home_enu_m,
                                     start_seq=store.current_seq)
        self._runner_revision = store.revision
        self._published_seq = -1
        self._mission_landing = False

    # ----- the tick -----
    def _mission_reference(self, now_s: float, view: ap.VehicleView) -> ap.ReferenceRow:
        """The reference in the mission mode at ``now_s``."""
        runner = self._runner
        on_ground = self.landed_state == ap.LandedState.ON_GROUND
        # ArduCopter's auto_armed: set by MISSION_START, or by having taken off (GUIDED's takeoff sets it).
        waiting = on_ground and self.mission_family.needs_mission_start and not (self._auto_armed or self._has_flown)
        if runner is None or waiting:
            return self._idle_or_hold(view)
        store = self._mission_store
        if store.current_seq != self._published_seq and self._published_seq >= 0:
            runner.jump(store.current_seq)  # MISSION_SET_CURRENT from a ground station
        leg = runner.leg(now_s, view.pos_m, landed=on_ground)
        self._publish(runner)
        dt = self._tick_s
        if leg.kind is LegKind.HOLD:
            if on_ground:
                if self.armed and not self.mission_family.rtl_item_changes_mode:
                    self._disarm("Disarming: mission complete")  # ModeAuto::exit_mission on the ground
                return self._idle_or_hold(view)
            if leg.goal_m is not None:
                return self._carrot_towards(leg.goal_m, leg.speed_mps, dt, self.mission_family.accel_mps2(self.params))
            return self._hold_here(view)
        if leg.kind is LegKind.RTL:
            if self.mission_family.rtl_item_changes_mode:
                self._enter(self.facts.rtl_mode)
                return self._rtl_reference(view, dt)
            return self._mission_rtl(view, dt)
        if leg.kind is LegKind.TAKEOFF:
            if on_ground:
                if not self._mission_spooling:
                    self._mission_spooling = True
                    self._spool_until_s = now_s + self.spool_up_s
                if now_s < self._spool_until_s:
                    return ap.ReferenceRow(pos_m=np.array([view.pos_m[0], view.pos_m[1], -1.0]), yaw_rad=self._hold_yaw)
                self.landed_state = ap.LandedState.TAKEOFF
            self._mission_spooling = False
            if self.landed_state == ap.LandedState.TAKEOFF and view.pos_m[2] - self.home_enu_m[2] > 0.5:
                self.landed_state = ap.LandedState.IN_AIR
            return self._carrot_towards(leg.goal_m, self.takeoff_speed_mps, dt, self.takeoff_accel_mps2)
        if leg.kind is LegKind.LAND:
            return self._land_over(leg.goal_m, leg.speed_mps, view, dt)
        return self._carrot_towards(leg.goal_m, leg.speed_mps, dt, self.mission_family.accel_mps2(self.params))

    def _publish(self, runner: MissionRunner) -> None:
        store = self._mission_store
        for seq in runner.reached:
            store.item_reached(seq)
        runner.reached.clear()
        store.current_seq = runner.seq
        self._published_seq = runner.seq
        store.set_progress(M.MISSION_STATE_COMPLETE if runner.finished else M.MISSION_STATE_ACTIVE, IN_MISSION_MODE)

    def _mission_left(self) -> None:
        """The mission mode was left: a mission under way is paused."""
        store, runner = self._mission_store, self._runner
        if store is not None and runner is not None:
            store.set_progress(M.MISSION_STATE_COMPLETE if runner.finished else M.MISSION_STATE_PAUSED, None)

    def _idle_or_hold(self, view: ap.VehicleView) -> ap.ReferenceRow:
        if self.landed_state == ap.LandedState.ON_GROUND:
            return ap.ReferenceRow(pos_m=np.array([view.pos_m[0], view.pos_m[1], -1.0]), yaw_rad=view.yaw_rad)
        return self._hold_here(view)

    def _hold_here(self, view: ap.VehicleView) -> ap.ReferenceRow:
        if self._hold_m is None or self._carrot_m is not None:
            self._hold_m = (self._carrot_m if self._carrot_m is not None else view.pos_m).copy()
            self._carrot_m = None
        return ap.ReferenceRow(pos_m=self._hold_m.copy(), yaw_rad=self._hold_yaw)

    def _land_over(self, goal_m: np.ndarray, speed_mps: float, view: ap.VehicleView, dt: float) -> ap.ReferenceRow:
        """Fly over ``goal_m`` at the present altitude, then descend at the landing speed."""
        above = np.array([goal_m[0], goal_m[1], max(view.pos_m[2], goal_m[2])])
        if not self._mission_landing:
            if self._carrot_m is not None:
                above[2] = self._carrot_m[2]
            row = self._carrot_towards(above, speed_mps, dt, self.mission_family.accel_mps2(self.params))
            if math.hypot(view.pos_m[0] - goal_m[0], view.pos_m[1] - goal_m[1]) > 1.0 or \
                    not np.array_equal(self._carrot_m, above):
                return row
            self._mission_landing = True
            self._carrot_m = None
            self.landed_state = ap.LandedState.LANDING
        return ap.ReferenceRow(pos_m=np.array([goal_m[0], goal_m[1], view.pos_m[2]]),
                            vel_mps=np.array([0.0, 0.0, -self.land_speed_mps]),
                            track_pos=np.array([True, True, False]), yaw_rad=self._hold_yaw)

    def _mission_rtl(self, view: ap.VehicleView, dt: float) -> ap.ReferenceRow:
        """ArduCopter's RTL item inside AUTO: climb to the RTL altitude, fly over the destination, land."""
        if self._mission_landing:
            return self._land_over(self.rtl_destination_m(view.pos_m), self.rtl_speed_mps, view, dt)
        destination = self.rtl_destination_m(view.pos_m)
        alt = max(self.rtl_alt_m + self.home_enu_m[2], view.pos_m[2])
        if self._carrot_m is not None and self._carrot_m[2] >= alt - 0.5:
            goal = np.array([destination[0], destination[1], self._carrot_m[2]])
        else:
            goal = np.array([view.pos_m[0], view.pos_m[1], alt])
        row = self._carrot_towards(goal, self.rtl_speed_mps, dt)
        if math.hypot(view.pos_m[0] - destination[0], view.pos_m[1] - destination[1]) < 1.0 and \
                np.array_equal(self._carrot_m, goal):
            return self._land_over(destination, self.rtl_speed_mps, view, dt)
        return row

    def guided_goto(self, goal_m: np.ndarray) -> bool:
        """A GUIDED go-to (ArduPilot's MISSION_ITEM with current 2): taken in the external mode only, as a
        position target (refused as one is: on the ground, outside the fence)."""
        return self.mode == self.facts.external_mode and self.offer_target(ap.Target(pos_m=goal_m))

    # ----- rally points -----
    def rtl_destination_m(self, here_m: np.ndarray) -> np.ndarray:
        """Where RTL lands: home or a rally point, as the family chooses (fleet ENU, m)."""
        store, position = self._mission_store, self._mission_position
        if store is None or not store.items[RALLY]:
            return self.home_enu_m
        rally = [p for p in map(position, store.items[RALLY]) if p is not None]
        point = self.mission_family.rally_point(self.params, here_m, self.home_enu_m, rally)
        return np.array([point[0], point[1], self.home_enu_m[2]])

    # ----- geofence -----
    def uploaded_fence(self) -> Fence | None:
        """The fence uploaded with the mission protocol (None: none, or one that makes no fence)."""
        store = self._mission_store
        if store is None or not store.items[FENCE]:
            return None
        cached = self._fence_cache
        if cached is None or cached[0] != store.revision:
            try:
                fence = fence_from_items(store.items[FENCE], self._mission_position)
            except FenceError as exc:
                self.say(M.MAV_SEVERITY_WARNING, f"Fence ignored: {exc}")
                fence = Fence(())
            self._fence_cache = cached = (store.revision, fence)
        return None if cached[1].empty else cached[1]

    def uploaded_fence_problem(self, pos_m: np.ndarray, *, setpoint: bool = True) -> str | None:
        """Why a destination (``setpoint``: a position setpoint; else a reposition's point) lies outside
        the enforced uploaded fence, or None."""
        fence = self.uploaded_fence()
        family = self.mission_family
        if fence is None or not family.fence_enabled(self.params) or (setpoint and not family.fence_refuses_setpoints):
            return None
        breach = fence.breach(pos_m[:2], inclusion_union=self.mission_family.fence_inclusion_union)
        return None if breach is None else f"Target outside fence: {breach}"

    def _check_uploaded_fence(self, view: ap.VehicleView) -> None:
        """Enforce the uploaded fence on the vehicle (armed and airborne), with the family's breach action."""
        family = self.mission_family
        fence = self.uploaded_fence()
        if fence is None or not self.armed or self.landed_state == ap.LandedState.ON_GROUND \
                or not family.fence_enabled(self.params):
            self._fence_breached = False
            return
        accel = family.fence_braking_accel_mps2(self.params)
        point = view.pos_m[:2] if accel is None else braking_point_en_m(view.pos_m, view.vel_mps, accel)
        breach = fence.breach(point, inclusion_union=family.fence_inclusion_union)
        if breach is None:
            self._fence_breached = False
            return
        if self._fence_breached:
            return
        self._fence_breached = True
        self.say(M.MAV_SEVERITY_CRITICAL, f"Geofence breached: {breach}")
        mode = family.fence_action_mode(self.params)
        if mode is not None and self.mode != mode and self.behaviour not in (ap.Behaviour.LAND, ap.Behaviour.RTL):
            self._enter(mode)


# Last: sitl_sim.autopilot mixes MissionFlight in and imports this module first; the rows, modes and
# landed states the methods build are read from it only when they run.
from sitl_sim import autopilot as ap  # noqa: E402
