"""The commands a vehicle answers: COMMAND_LONG / COMMAND_INT (MAV_CMD_*) and SET_MODE.

Each runs on the vehicle's autopilot or its stream schedule and gives the MAV_RESULT of the
one COMMAND_ACK the endpoint sends; some are followed by a message (REQUEST_MESSAGE and
friends), which :func:`follow_up_message` names. Why a command was refused goes out as
STATUSTEXT (the autopilot's events).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Container

import numpy as np

from protocol.autopilot_family import FORCE_ARM_MAGIC
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic, geodetic_to_enu
from sitl_sim.autopilot import ACCEPTED, DENIED, UNSUPPORTED, Autopilot
from sitl_sim.streams import StreamSchedule


def follow_up_message(command: int, p: tuple[float, ...]) -> int | None:
    """The message id a command asks to be sent after its ACK, if any."""
    return {M.MAV_CMD_REQUEST_MESSAGE: int(p[0]) if math.isfinite(p[0]) else -1,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION}.get(command)


class CommandHandler:
    """Runs one vehicle's commands.

    Args:
        autopilot: the vehicle's personality.
        home_alt_amsl_m: its home altitude (NAV_TAKEOFF's param7 may be relative to it), m.
        streams: its stream schedule (MAV_CMD_SET_MESSAGE_INTERVAL).
        buildable: the message ids it can send (MAV_CMD_REQUEST_MESSAGE).
        fleet_origin: the fleet frame's geodetic origin (MAV_CMD_DO_REPOSITION's point).
        read_pos_m: the vehicle's position now, fleet ENU (a reposition's NaN coordinates keep it).
    """

    def __init__(self, *, autopilot: Autopilot, home_alt_amsl_m: float, streams: StreamSchedule,
                 buildable: Container[int], fleet_origin: GeoPoint, read_pos_m: Callable[[], np.ndarray]) -> None:
        self.autopilot = autopilot
        self.home_alt_amsl_m = home_alt_amsl_m
        self.streams = streams
        self.buildable = buildable
        self.fleet_origin = fleet_origin
        self.read_pos_m = read_pos_m

    def run(self, command: int, p: tuple[float, ...], *, frame: int | None = None) -> int:
        """Run MAV_CMD ``command`` with params ``p`` (param1..param7) and return its MAV_RESULT;
        ``frame``: a COMMAND_INT's frame (its param5, param6 are degrees x 1e7), None for COMMAND_LONG."""
        ap = self.autopilot
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                ap.say(M.MAV_SEVERITY_WARNING, "Arm: param1 must be 0 or 1")
                return DENIED
            # Unused params may be NaN (MAVSDK sends them so); NaN is "not forced".
            return ap.arm(p[0] == 1.0, force=math.isfinite(p[1]) and round(p[1]) == FORCE_ARM_MAGIC)
        if command == M.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(p[6], self.home_alt_amsl_m)
        if command == M.MAV_CMD_NAV_LAND:
            return ap.land()
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch()
        if command == M.MAV_CMD_DO_SET_MODE:
            if not all(map(math.isfinite, p[:3])):  # base mode and the custom (main, sub) mode
                ap.say(M.MAV_SEVERITY_WARNING, "Mode change denied: mode must be a number")
                return DENIED
            try:
                mode = ap.facts.mode_from_command(p)
            except ValueError:
                return ap.unknown_mode_result(p)
            return ap.set_mode(mode)
        if command in (M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE) and not math.isfinite(p[0]):
            ap.say(M.MAV_SEVERITY_WARNING, "Message id must be a number")
            return DENIED
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.streams.set_interval(int(p[0]), p[1])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return ACCEPTED if int(p[0]) in self.buildable else DENIED
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return ACCEPTED
        if command == M.MAV_CMD_GET_HOME_POSITION:
            return ACCEPTED
        if command == M.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, frame)
        if command == M.MAV_CMD_MISSION_START:
            return ap.start_mission(p[0])
        return UNSUPPORTED

    def _reposition(self, p: tuple[float, ...], frame: int | None) -> int:
        """MAV_CMD_DO_REPOSITION: param1 ground speed (m/s; not positive or NaN: the default), param2
        flags (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), param5, param6 latitude, longitude (NaN: here),
        param7 altitude AMSL, above home in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (NaN: this altitude)."""
        ap = self.autopilot
        here_m = self.read_pos_m()
        here = enu_to_geodetic(here_m, self.fleet_origin)
        scale = 1e-7 if frame is not None else 1.0
        lat = p[4] * scale if math.isfinite(p[4]) else float(here[0])
        lon = p[5] * scale if math.isfinite(p[5]) else float(here[1])
        if not math.isfinite(p[6]):
            alt = float(here[2])
        else:
            alt = p[6] + (self.home_alt_amsl_m if frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT else 0.0)
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            ap.say(M.MAV_SEVERITY_WARNING, "Reposition denied: bad coordinates")
            return DENIED
        goal_m = np.asarray(geodetic_to_enu(lat, lon, alt, self.fleet_origin), float).reshape(3)
        problem = ap.fence_problem(goal_m) or ap.uploaded_fence_problem(goal_m, setpoint=False)
        if problem is not None:
            ap.say(M.MAV_SEVERITY_WARNING, problem)
            return DENIED
        flags = int(p[1]) if math.isfinite(p[1]) else 0
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        return ap.reposition(goal_m, speed, change_mode=bool(flags & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE))

    def run_set_mode(self, custom_mode: int) -> int | None:
        """SET_MODE to ``custom_mode``: its MAV_RESULT, or None (no ACK) for a mode the family
        does not have, which is said."""
        ap = self.autopilot
        try:
            mode = ap.facts.mode_from_set_mode(custom_mode)
        except ValueError as exc:
            ap.say(M.MAV_SEVERITY_WARNING, f"Mode change denied: {exc}")
            return None
        return ap.set_mode(mode)
