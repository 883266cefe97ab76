"""Flying an uploaded mission: the mission items and the vehicle's state -> the leg to fly now.

Pure logic, no I/O and no autopilot: :class:`MissionRunner` walks the items as the family's
mission executor does (PX4's Navigator ``Mission``, ArduCopter's ``ModeAuto`` with
``AP_Mission``), and the autopilot flies each :class:`Leg` it hands out with its own
primitives (:mod:`sitl_sim.mission_flight`). Positions are in the fleet frame (ENU, m).

What a family does differently is a :class:`MissionRules`: where the mission starts (ArduPilot's
item 0 is home), how close a waypoint must be to count as reached (PX4: the item's acceptance
radius, else NAV_ACC_RAD, and NAV_MC_ALT_RAD vertically; ArduCopter: WPNAV_RADIUS in 3-D, the
item's param2 ignored), the cruise speed (MPC_XY_CRUISE, WPNAV_SPEED), and whether a mission
started on the ground climbs by itself (PX4 takes off to MIS_TAKEOFF_ALT when the first item is
no takeoff; ArduCopter needs a NAV_TAKEOFF first).

Items flown: NAV_WAYPOINT (param1 hold time, s; param2 acceptance radius, m), NAV_LOITER_TIME
(hold param1 s), NAV_LOITER_UNLIM (hold for good), NAV_TAKEOFF, NAV_LAND (lat/lon 0: where the
vehicle is), NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED (param2 m/s; -1 or 0: unchanged). Other
commands (camera, gimbal, ROI, ...) are passed over as reached, as neither family waits on them.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, geodetic_to_enu
from protocol.mission import float_frame
from sitl_sim.mission_server import DEG_E7, MissionItem

NAV_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LOITER_UNLIM,
                          M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH})
"""The navigation commands a mission flies (the others are passed over)."""
HOLD_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME})
"""Commands whose param1 is a hold time at the point, s."""


class LegKind(enum.Enum):
    """What the autopilot flies for one leg."""

    GOTO = "goto"        # fly to goal_m at speed_mps and stop there
    TAKEOFF = "takeoff"  # climb straight up to goal_m's altitude
    LAND = "land"        # descend over goal_m and land
    RTL = "rtl"          # the family's return to launch
    HOLD = "hold"        # the mission is over: hold at goal_m, or where the vehicle stops (None)


@dataclass(frozen=True)
class Leg:
    """One leg: its kind, its point (fleet ENU, m; None: where the vehicle is) and speed, m/s."""

    kind: LegKind
    goal_m: np.ndarray | None
    speed_mps: float


HOLD_LEG = Leg(LegKind.HOLD, None, 0.0)


@dataclass(frozen=True, kw_only=True)
class MissionRules:
    """How one family flies a mission.

    Attributes:
        first_seq: the first item flown (1 on ArduPilot, whose item 0 is home).
        acceptance_radius_m: a waypoint is reached this close, m (NAV_ACC_RAD, WPNAV_RADIUS).
        item_radius_counts: a waypoint's param2 above 0 replaces it (PX4; ArduCopter ignores it).
        alt_acceptance_m: the vertical acceptance, m (PX4 NAV_MC_ALT_RAD); None: the radius is 3-D.
        cruise_speed_mps: the speed between waypoints until a DO_CHANGE_SPEED, m/s.
        ground_takeoff_alt_m: a mission started on the ground whose first item is no takeoff first
            climbs this high above home (PX4 MIS_TAKEOFF_ALT); None: it needs a NAV_TAKEOFF.
        hold_at_last_point: at the end it holds at the last leg's point (PX4's set_loiter_item at the
            current setpoint); else where it stops (ArduCopter's loiter_start at the stopping point).
    """

    first_seq: int
    acceptance_radius_m: float
    item_radius_counts: bool
    alt_acceptance_m: float | None
    cruise_speed_mps: float
    ground_takeoff_alt_m: float | None
    hold_at_last_point: bool


ItemPosition = Callable[[MissionItem], np.ndarray | None]
"""An item's point in the fleet frame (ENU, m), or None when its latitude and longitude are 0."""


def item_position_enu(item: MissionItem, *, fleet_origin: GeoPoint, home_alt_amsl_m: float) -> np.ndarray | None:
    """The point of a mission item in the fleet frame (ENU, m): MAV_FRAME_GLOBAL altitudes are AMSL,
    relative and terrain ones above home (the simulated ground is flat at home); None for a latitude
    and longitude of 0, which both families read as "where the vehicle is"."""
    if item.x == 0 and item.y == 0:
        return None
    frame = float_frame(item.frame)
    alt_amsl_m = item.z if frame == M.MAV_FRAME_GLOBAL else home_alt_amsl_m + item.z
    return np.asarray(geodetic_to_enu(item.x / DEG_E7, item.y / DEG_E7, alt_amsl_m, fleet_origin), float).reshape(3)


def first_nav_command(items: Sequence[MissionItem], first_seq: int) -> int | None:
    """The command of the first navigation item from ``first_seq`` on, or None."""
    return next((item.command for item in items[first_seq:] if item.command in NAV_COMMANDS), None)


class MissionRunner:
    """One run through a mission, from ``start_seq``.

    Args:
        items: the mission items (a snapshot: an upload during the flight is flown from the next start).
        rules: the family's :class:`MissionRules`.
        position: an item's point (:func:`item_position_enu` with the vehicle's frame).
        home_m: home in the fleet frame (heights are above it).
        start_seq: the item to start at (below ``rules.first_seq``: the first).

    :meth:`leg` is called every autopilot tick; :attr:`reached` collects the sequence numbers reached
    (for MISSION_ITEM_REACHED), :attr:`seq` is the current item, :attr:`finished` says the mission is over.
    """

    def __init__(self, items: Sequence[MissionItem], *, rules: MissionRules, position: ItemPosition,
                 home_m: np.ndarray, start_seq: int) -> None:
        self.items = list(items)
        self.rules = rules
        self._position = position
        self._home_m = home_m
        self.seq = max(start_seq, rules.first_seq)
        self.reached: list[int] = []
        self.finished = self.seq >= len(self.items)
        self._speed_mps = rules.cruise_speed_mps
        self._leg: Leg | None = None
        self._arrived_s: float | None = None
        self._climb_first: Leg | None = None  # PX4's climb before a mission started on the ground
        self._climb_checked = False
        self._airborne = False
        self._last_goal_m: np.ndarray | None = None

    def jump(self, seq: int) -> None:
        """Make ``seq`` the current item (MISSION_SET_CURRENT, MAV_CMD_DO_SET_MISSION_CURRENT)."""
        self.seq = max(seq, self.rules.first_seq)
        self.finished = self.seq >= len(self.items)
        self._leg, self._arrived_s = None, None

    def leg(self, now_s: float, pos_m: np.ndarray, *, landed: bool) -> Leg:
        """The leg to fly at ``now_s`` with the vehicle at ``pos_m`` (``landed``: on the ground)."""
        if not landed:
            self._airborne = True
        if not self._climb_checked:
            self._climb_checked = True
            if landed and self.rules.ground_takeoff_alt_m is not None and \
                    first_nav_command(self.items, self.seq) not in (M.MAV_CMD_NAV_TAKEOFF, None):
                goal = pos_m.copy()
                goal[2] = self._home_m[2] + self.rules.ground_takeoff_alt_m
                self._climb_first = Leg(LegKind.TAKEOFF, goal, 0.0)
        if self._climb_first is not None:
            if not self._climbed(self._climb_first, pos_m):
                return self._climb_first
            self._climb_first = None
        while not self.finished:
            item = self.items[self.seq]
            if item.command not in NAV_COMMANDS:
                self._do_command(item)
                self._advance()
                continue
            if self._leg is None:
                self._leg = self._start(item, pos_m)
                self._last_goal_m = self._leg.goal_m
            if not self._complete(item, self._leg, now_s, pos_m, landed):
                return self._leg
            self._advance()
        if self.rules.hold_at_last_point and self._last_goal_m is not None:
            return Leg(LegKind.HOLD, self._last_goal_m, self._speed_mps)
        return HOLD_LEG

    # ----- one item -----
    def _do_command(self, item: MissionItem) -> None:
        if item.command == M.MAV_CMD_DO_CHANGE_SPEED:
            speed = item.params[1]
            if math.isfinite(speed) and speed > 0:  # -1 (and 0 here): no change
                self._speed_mps = speed

    def _start(self, item: MissionItem, pos_m: np.ndarray) -> Leg:
        point = self._position(item)
        if item.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return Leg(LegKind.RTL, None, self._speed_mps)
        if item.command == M.MAV_CMD_NAV_TAKEOFF:
            goal = pos_m.copy()
            goal[2] = point[2] if point is not None else self._home_m[2] + item.z
            return Leg(LegKind.TAKEOFF, goal, 0.0)
        if item.command == M.MAV_CMD_NAV_LAND:
            goal = pos_m.copy() if point is None else point
            return Leg(LegKind.LAND, goal, self._speed_mps)
        if point is None:  # a waypoint at 0, 0: here, at its altitude
            point = pos_m.copy()
            point[2] = self._home_m[2] + item.z
        return Leg(LegKind.GOTO, point, self._speed_mps)

    def _complete(self, item: MissionItem, leg: Leg, now_s: float, pos_m: np.ndarray, landed: bool) -> bool:
        if leg.kind is LegKind.TAKEOFF:
            return self._climbed(leg, pos_m)
        if leg.kind in (LegKind.LAND, LegKind.RTL):
            return landed and self._airborne
        if not self._arrived(item, leg, pos_m):
            return False
        if item.command == M.MAV_CMD_NAV_LOITER_UNLIM:
            return False
        if self._arrived_s is None:
            self._arrived_s = now_s
        hold_s = item.params[0] if item.command in HOLD_COMMANDS and math.isfinite(item.params[0]) else 0.0
        return now_s - self._arrived_s >= max(hold_s, 0.0)

    def _arrived(self, item: MissionItem, leg: Leg, pos_m: np.ndarray) -> bool:
        rules = self.rules
        radius_m = rules.acceptance_radius_m
        if rules.item_radius_counts and item.command == M.MAV_CMD_NAV_WAYPOINT and math.isfinite(item.params[1]) \
                and item.params[1] > 0:
            radius_m = item.params[1]
        offset = pos_m - leg.goal_m
        if rules.alt_acceptance_m is None:
            return float(np.linalg.norm(offset)) <= radius_m
        return math.hypot(offset[0], offset[1]) <= radius_m and abs(offset[2]) <= rules.alt_acceptance_m

    def _climbed(self, leg: Leg, pos_m: np.ndarray) -> bool:
        tolerance_m = self.rules.alt_acceptance_m if self.rules.alt_acceptance_m is not None else 0.3
        return pos_m[2] >= leg.goal_m[2] - tolerance_m

    def _advance(self) -> None:
        self.reached.append(self.seq)
        self.seq += 1
        self._leg, self._arrived_s = None, None
        if self.seq >= len(self.items):
            self.finished = True
            self.seq = len(self.items) - 1
