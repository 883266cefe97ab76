"""A MAVProxy module (``--load-module tests.interop.mavproxy_mission``) for the mission interop test.

It types what a MAVProxy user types, each once the vehicle shows the previous one took effect:
``wp load mission.txt`` and ``fence load fence.txt`` (files in MAVProxy's working directory),
``mode guided``, ``arm throttle``, ``takeoff 10``, ``mode auto`` once up, and ``wp list`` once
the mission's last item is reached.
"""
from __future__ import annotations

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

MISSION_FILE = "mission.txt"
FENCE_FILE = "fence.txt"
TAKEOFF_ALT_M = 10
LAST_SEQ = 4  # home, takeoff, two waypoints, RTL


class MissionSession(mp_module.MPModule):
    """Loads a mission and a fence, takes off in GUIDED, flies the mission in AUTO, lists it."""

    def __init__(self, mpstate) -> None:
        super().__init__(mpstate, "mission_session", "wp load, fence load, fly AUTO, wp list")
        self.step = 0

    def mavlink_packet(self, m) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            armed = bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if self.step == 0:
                self._type(f"wp load {MISSION_FILE}")
            elif self.step == 3 and mavutil.mode_string_v10(m) == "GUIDED":
                self._type("arm throttle")
            elif self.step == 4 and armed:
                self._type(f"takeoff {TAKEOFF_ALT_M}")
        elif kind == "MISSION_ACK" and m.type == mavutil.mavlink.MAV_MISSION_ACCEPTED:
            if self.step == 1 and m.mission_type == mavutil.mavlink.MAV_MISSION_TYPE_MISSION:
                self._type(f"fence load {FENCE_FILE}")
            elif self.step == 2 and m.mission_type == mavutil.mavlink.MAV_MISSION_TYPE_FENCE:
                self._type("mode guided")
        elif kind == "GLOBAL_POSITION_INT" and self.step == 5 and m.relative_alt >= (TAKEOFF_ALT_M - 0.5) * 1000:
            self._type("mode auto")
        elif kind == "MISSION_ITEM_REACHED" and self.step == 6 and m.seq == LAST_SEQ:
            self._type("wp list")

    def _type(self, line: str) -> None:
        self.step += 1
        self.mpstate.functions.process_stdin(line)


def init(mpstate) -> MissionSession:
    return MissionSession(mpstate)
