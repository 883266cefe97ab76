"""The commands a vehicle answers: COMMAND_LONG / COMMAND_INT (MAV_CMD_*) and SET_MODE.

Each runs on the vehicle's autopilot or its stream schedule and gives the MAV_RESULT of the
one COMMAND_ACK the endpoint sends; some are followed by a message (REQUEST_MESSAGE and
friends), which :func:`follow_up_message` names. Why a command was refused goes out as
STATUSTEXT (the autopilot's events).
"""
from __future__ import annotations

import math
from collections.abc import Container

from protocol.autopilot_family import FORCE_ARM_MAGIC
from protocol.dialect import mavlink as M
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
    """

    def __init__(self, *, autopilot: Autopilot, home_alt_amsl_m: float, streams: StreamSchedule,
                 buildable: Container[int]) -> None:
        self.autopilot = autopilot
        self.home_alt_amsl_m = home_alt_amsl_m
        self.streams = streams
        self.buildable = buildable

    def run(self, command: int, p: tuple[float, ...]) -> int:
        """Run MAV_CMD ``command`` with params ``p`` (param1..param7) and return its MAV_RESULT."""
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
        return UNSUPPORTED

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
