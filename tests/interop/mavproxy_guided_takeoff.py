"""A MAVProxy module (``--load-module tests.interop.mavproxy_guided_takeoff``) for the interop test.

MAVProxy runs ``--cmd`` before it has heard the vehicle, when it cannot yet map "guided" to
ArduCopter's mode number; this module types the same commands, ``mode guided``,
``arm throttle`` and ``takeoff 10``, each once the vehicle's HEARTBEAT shows the previous
one took effect, through MAVProxy's own command processor.
"""
from __future__ import annotations

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

TAKEOFF_ALT_M = 10


class GuidedTakeoff(mp_module.MPModule):
    """Sends ``mode guided``, ``arm throttle``, ``takeoff 10`` as the vehicle gets ready for each."""

    def __init__(self, mpstate) -> None:
        super().__init__(mpstate, "guided_takeoff", "GUIDED, arm, takeoff")
        self.step = 0

    def mavlink_packet(self, m) -> None:
        if m.get_type() != "HEARTBEAT" or m.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            return
        armed = bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if self.step == 0:
            self._type("mode guided")
        elif self.step == 1 and mavutil.mode_string_v10(m) == "GUIDED":
            self._type("arm throttle")
        elif self.step == 2 and armed:
            self._type(f"takeoff {TAKEOFF_ALT_M}")

    def _type(self, line: str) -> None:
        self.step += 1
        self.mpstate.functions.process_stdin(line)


def init(mpstate) -> GuidedTakeoff:
    return GuidedTakeoff(mpstate)
