"""Hold our autopilot personalities to the firmware: probe both with one sequence, write the differences.

``python -m benchmarks.autopilot_fidelity [--family ardupilot|px4|both] [--output docs/autopilot-fidelity.md]``

For each family it starts the real firmware (ArduCopter SITL or PX4 SITL with SIH, found and
run by :mod:`benchmarks.peers`) and our personality of it (``sitl-fleet --count 1
--autopilot ardupilot|px4``), both at speed-up 1 and at the same home, and runs
:func:`probe` on each at the same time, over the link a ground station uses (ArduCopter: TCP
SERIAL0; PX4: the offboard/API UDP link, bound as ``udpin:127.0.0.1:14540+I``; the
personality: its TCP port for ArduPilot, its UDP port for PX4). The probe records

(a) the messages streamed by default (a few seconds from the first HEARTBEAT), after the
    ground station's SET_MESSAGE_INTERVAL requests, and again once the vehicle is armable;
(b) the parameters a ground station reads (PARAM_REQUEST_READ by name; "absent" when no
    PARAM_VALUE comes);
(c) the COMMAND_ACK result of each command in each state (ground, disarmed; armed on the
    ground; in the air), including mode changes, an unknown command id, NAV_TAKEOFF below home
    on PX4 and disarm in flight with and without force;
(d) boot to armable (the SYS_STATUS pre-arm bit, and the first accepted arm, from the process
    start), the self-disarm of a vehicle armed on the ground, and the landed-state sequence
    (EXTENDED_SYS_STATE) of a short takeoff and landing,

and writes a Markdown table per part, firmware beside personality, with every difference
listed at the end. Nothing of the ground station is used, so the probe measures the
vehicles, not our adapters. A run takes about two and a half minutes per family (ArduCopter's
boot to armable dominates); ``both`` probes the two families at once.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime
import math
import platform
import re
import shlex
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from protocol.dialect import mavlink
from protocol.link import Link, open_link
from benchmarks.common import reap
from benchmarks.peers import DEFAULT_HOME, Home, PeerNotFound, PeerSet, PeerStartError

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = ROOT / "docs" / "autopilot-fidelity.md"
FAMILIES = ("ardupilot", "px4")

GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER
STREAM_WINDOW_S = 4.0  # how long, in the vehicle's time, each stream measurement counts messages
WINDOWS_S = {"by default": STREAM_WINDOW_S, "after the requests": STREAM_WINDOW_S, "once armable": 2.0}
RATE_WALL_LIMIT = 4.0  # a measurement waits at most this many windows of wall time
SETTLE_S = 0.5  # after the interval requests, before counting
COMMAND_TIMEOUT_S = 3.0
PARAM_TIMEOUT_S = 1.5  # no PARAM_VALUE within this long: "absent"
ARMABLE_TIMEOUT_S = 120.0
ARM_RETRY_S = 2.0
SELF_DISARM_TIMEOUT_S = 20.0
CLIMB_TIMEOUT_S = 30.0
LANDING_TIMEOUT_S = 45.0
SETPOINT_HZ = 20.0
OFFBOARD_PRESTREAM_S = 1.0
TAKEOFF_HEIGHT_M = 5.0  # above home
PERSONALITY_START_TIMEOUT_S = 60.0
UNKNOWN_COMMAND = 65123  # in no MAVLink dialect
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that forces it

REQUESTED_STREAMS_HZ = {"LOCAL_POSITION_NED": 20.0, "ATTITUDE": 10.0, "GLOBAL_POSITION_INT": 5.0, "SYS_STATUS": 1.0}
# Not part of a ground station's requests, but the probe's landed-state record needs it.
EXTRA_STREAMS_HZ = {"EXTENDED_SYS_STATE": 5.0, "HEARTBEAT": 1.0}

PARAMETERS = {
    "ardupilot": ("MAV_SYSID", "SYSID_THISMAV", "MAV_GCS_SYSID", "SYSID_MYGCS", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT",
                  "GUID_TIMEOUT", "FENCE_ENABLE", "FENCE_RADIUS", "FENCE_ALT_MAX", "DISARM_DELAY", "WPNAV_SPEED",
                  "WPNAV_ACCEL", "WPNAV_SPEED_UP", "PSC_ACC_XY_FILT", "PSC_JERK_XY", "PSC_JERK_Z", "PSC_NE_ACC_MAX",
                  "PSC_NE_JERK_MAX", "PSC_D_ACC_MAX", "PSC_D_JERK_MAX", "PSC_POSXY_P", "ANGLE_MAX",
                  "WPNAV_RADIUS", "MIS_RESTART", "FENCE_TYPE", "FENCE_ACTION", "FENCE_MARGIN", "RALLY_INCL_HOME",
                  "RALLY_LIMIT_KM", "RTL_ALT",
                  "FOLL_ENABLE"),  # the other FOLL_* show once it is 1 (tests/peers/test_follow.py reads them)
    "px4": ("MAV_SYS_ID", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_RC_IN_MODE", "COM_DISARM_PRFLT", "COM_DISARM_LAND",
            "MIS_TAKEOFF_ALT", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_ACC_HOR_MAX", "MPC_JERK_AUTO", "MPC_JERK_MAX",
            "MPC_Z_VEL_MAX_UP", "MPC_TKO_SPEED", "MPC_LAND_SPEED", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST",
            "NAV_DLL_ACT", "MPC_TILTMAX_AIR", "NAV_ACC_RAD", "NAV_MC_ALT_RAD", "MPC_XY_CRUISE", "GF_ACTION",
            "GF_PREDICT", "RTL_TYPE", "RTL_RETURN_ALT", "FLW_TGT_HT", "FLW_TGT_DST", "FLW_TGT_FA", "FLW_TGT_ALT_M",
            "FLW_TGT_MAX_VEL", "FLW_TGT_RS"),
}
ARM_ATTEMPTS = "arm attempts until accepted"
QUICK_PARAMETERS = {"ardupilot": ("MAV_SYSID", "SYSID_THISMAV", "MAV_GCS_SYSID", "SYSID_MYGCS", "FENCE_ENABLE"),
                    "px4": ("MAV_SYS_ID", "MIS_TAKEOFF_ALT", "COM_OF_LOSS_T")}

# Where the personality differs from the firmware on purpose, and why: (family, item) -> reason, the item
# as the tables name it ("stream NAME" for a message's rate). The report marks such a difference
# "explained" and gives the reason; a difference not named here is "different".
_ONE_OFF = ("not a stream: one-off messages of the firmware's own boot (texts of sensors, EKF lanes and "
            "loggers the personality does not have, parameters it sets itself)")
_NOT_BUILT = ("not built: PX4 streams dozens of messages (sensors, estimator, Remote ID, mixer outputs) no "
              "formation ground station reads; at PX4's rates they add some 300 messages a second per vehicle, "
              "and a 250-vehicle sitl-fleet (pymavlink packs one in 5-9 µs, docs/performance.md) would lose its "
              "real time. The personality builds the messages a ground station flies by")
_CAPABILITIES = ("the firmware's bits less what the personality does not do: no FTP file system (it NAKs), no "
                 "attitude targets and no flight termination; it claims nothing it cannot answer (the mission "
                 "protocol, MISSION_FLOAT/INT, MISSION_FENCE, MISSION_RALLY, it answers as the firmware does, "
                 "sitl_sim.mission_server)")
_TILT = ("the tilt limit of the paper's vehicle model (35°, sitl_sim.control.DEFAULT_TILT_LIMIT_RAD), which the "
         "offline run (gcs simulate) flies too, so that a MAVLink flight and its offline twin saturate alike; the "
         "simulated controller reads the parameter, so setting the firmware's value flies with its limit")
_LOOP = ("at most one message per autopilot tick: sitl-fleet runs its autopilots at 40 Hz "
         "(sitl_sim.fleet.DEFAULT_LOOP_HZ) so that reports land on a 20 Hz ground station's ticks; PX4's 100 Hz "
         "ATTITUDE feeds an onboard computer's controller, not a formation ground station")
_ATTEMPTS = ("the probe retries every 2 s from its first attempt, which comes when the probe gets there (its "
             "schedule runs from the process start, and sitl-fleet's clock only starts after some 3 s of Python "
             "start-up); when the vehicle first accepted, on its own clock, is the measure, a row above")
_UNDECIDED = ("the firmware is undecided here (see 'How to read it'): armed in OFFBOARD on a hold setpoint at "
              "ground level, PX4 SIH sometimes detects a takeoff, refuses to disarm and never disarms itself, and "
              "other times disarms after COM_DISARM_PRFLT; the personality does the latter, what PX4 means to do")
_ARDUCOPTER_CLIMB = ("the personality spools up (MOT_SPOOL_TIME 0.5 s), then climbs at WPNAV_ACCEL_Z up to "
                     "WPNAV_SPEED_UP, its speed and acceleration fed forward to the paper's backstepping loops; "
                     "ArduCopter then still ramps its throttle until its land detector lets go and follows a "
                     "jerk-limited (PSC_JERK_Z) z-trajectory through its position controller, some 3 s more, which "
                     "is the position controller's business (another option's, issue #14 item 4), not the "
                     "personality's; a ground station waits for the altitude either way (ours with a margin)")
_TAKEOFF_BELOW_HOME = (
    "the firmware is undecided here (see 'How to read it': on the ground in one run, a hop in another, a late climb "
    "in a third, and the hop reports 'Takeoff detected' and goes on to AUTO.LOITER); the personality does what "
    "Navigator's Takeoff::set_takeoff_position says, a takeoff to where it is ('not descending'), so it stays on "
    "the ground in AUTO.TAKEOFF")
_PX4_CLIMB = ("the personality spools up (COM_SPOOLUP_TIME 1 s), then ramps its climb to MPC_TKO_SPEED over "
              "MPC_TKO_RAMP_T; PX4 also waits for its land detector's 'takeoff detected' and follows its jerk-limited "
              "auto trajectory (MPC_JERK_AUTO), and PX4 SIH took 10.7 s in one run and 19.6 s in another on this "
              "loaded machine: not modelled beyond that; a ground station waits for the altitude either way")
_MODE_UNDECIDED = ("PX4 SIH answers these two both ways about 12 s after boot, disarmed and before any setpoint: "
                   "OFFBOARD ACCEPTED and AUTO.LOITER TEMPORARILY_REJECTED in one run, the reverse in another; the "
                   "personality does what Commander's UserModeIntention::change says, any mode while disarmed "
                   "(armed, OFFBOARD needs setpoints), and a ground station that streams before asking for "
                   "OFFBOARD, and retries a TEMPORARILY_REJECTED, as ours does, flies either way")
_PX4_LANDING = ("follows from the climb above, and from PX4's land detector, which needs seconds of stillness "
                "(and, as 'How to read it' says, has detected a takeoff mid-landing); the personality lands at "
                "MPC_LAND_SPEED and disarms COM_DISARM_LAND after touching down")
EXPLAINED: dict[tuple[str, str], str] = {
    ("ardupilot", ARM_ATTEMPTS): _ATTEMPTS,
    ("ardupilot", "boot to SYS_STATUS pre-arm bit, s"): (
        "ArduCopter sets the bit for the current mode only, and so does the personality: STABILIZE's checks pass "
        "once its pre-arm bit's time has come (23.5 s), GUIDED's only once the EKF uses GPS (42 s); which one the "
        "probe sees first depends on whether its switch to GUIDED comes before 23.5 s of the vehicle's clock, and "
        "the two processes' clocks start a few seconds apart"),
    ("ardupilot", "SYS_STATUS pre-arm bit present/enabled/healthy just after the accepted arm"): (
        "ArduCopter runs its pre-arm checks only while disarmed, so the SYS_STATUS after an arm shows the last "
        "check before it, healthy in some runs and not in others; the personality's bit stays healthy while its "
        "checks pass"),
    ("ardupilot", "takeoff: time to 4.5 m above home, s"): _ARDUCOPTER_CLIMB,
    ("ardupilot", "arming to disarmed after the NAV_LAND, s"): "follows from the climb: " + _ARDUCOPTER_CLIMB,
    ("px4", ARM_ATTEMPTS): _ATTEMPTS,
    ("px4", "takeoff: time to 4.5 m above home, s"): _PX4_CLIMB,
    ("px4", "arming to disarmed after the NAV_LAND, s"): _PX4_LANDING,
    ("px4", "armed on the ground, disarms itself after, s"): _UNDECIDED,
    ("px4", "landed state 1.5 s after arming on the ground (OFFBOARD, hold setpoint at ground level)"): _UNDECIDED,
    ("px4", "on the ground: mode change to OFFBOARD, no setpoints yet"): _MODE_UNDECIDED,
    ("px4", "on the ground: mode change to AUTO.LOITER"): _MODE_UNDECIDED,
    ("px4", "armed on the ground: disarm without force"): _UNDECIDED,
    ("px4", "armed on the ground: disarm with force"): _UNDECIDED,
    ("px4", "stream GPS_GLOBAL_ORIGIN"): (
        "not a stream: PX4 sends GPS_GLOBAL_ORIGIN when its origin is set or moves, one in some windows and "
        "none in others; the personality's origin is its home from the start, and it answers "
        "MAV_CMD_REQUEST_MESSAGE 49"),
    ("px4", "stream GLOBAL_POSITION_INT"): _LOOP + " (PX4 asks for 50 Hz and sent 27-47 a second in these runs)",
    ("ardupilot", "stream STATUSTEXT"): _ONE_OFF,
    ("ardupilot", "stream PARAM_VALUE"): _ONE_OFF,
    ("ardupilot", "stream TIMESYNC"): (
        "ArduPilot starts a time synchronisation with the ground station; the personality answers a TIMESYNC "
        "but starts none: its time_boot_ms is the vehicle clock a ground station needs"),
    ("ardupilot", "stream GPS_GLOBAL_ORIGIN"): (
        "the firmware sent one unasked in this window; the personality sends it when asked "
        "(MAV_CMD_REQUEST_MESSAGE 49) once it has its EKF origin, as ArduPilot documents and as a ground station "
        "must ask anyway (ours asks every 2 s until it has it)"),
    ("ardupilot", "stream HOME_POSITION"): (
        "the firmware sent one unasked in this window; the personality sends it when asked "
        "(MAV_CMD_REQUEST_MESSAGE 242) once it has its EKF origin"),
    ("ardupilot", "AUTOPILOT_VERSION capabilities"): _CAPABILITIES + "; nor terrain or compass calibration",
    ("ardupilot", "FS_GCS_ENABLE"): (
        "5 (land) instead of the firmware's 0 (off): a simulated swarm whose ground station dies lands instead of "
        "hovering until its batteries are flat (README, 'A lost ground station'; tests/integration/"
        "test_gcs_loss.py); set FS_GCS_ENABLE 0 to fly as the stock firmware"),
    ("ardupilot", "ANGLE_MAX"): _TILT,
    ("px4", "AUTOPILOT_VERSION capabilities"): _CAPABILITIES,
    ("px4", "MPC_TILTMAX_AIR"): _TILT,
    ("px4", "stream ATTITUDE"): _LOOP,
    ("px4", "stream TIMESYNC"): (
        "PX4 runs a time synchronisation at 10 Hz; the personality answers a TIMESYNC but starts none: its "
        "time_boot_ms is the vehicle clock a ground station needs"),
    ("px4", "stream STATUSTEXT"): _ONE_OFF,
    ("px4", "stream PARAM_VALUE"): _ONE_OFF,
    **{("px4", f"stream {name}"): _NOT_BUILT for name in (
        "ALTITUDE", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET", "DISTANCE_SENSOR", "ESTIMATOR_STATUS", "HIGHRES_IMU",
        "MISSION_CURRENT", "ODOMETRY", "OPEN_DRONE_ID_LOCATION", "OPEN_DRONE_ID_SYSTEM", "PING", "SCALED_PRESSURE",
        "SERVO_OUTPUT_RAW", "VIBRATION")},
    ("px4", "landed states in the 10 s after the takeoff below home"): _TAKEOFF_BELOW_HOME,
    # The firmware that hopped detected its takeoff, finished it at once and went on to AUTO.LOITER.
    ("px4", "mode after the takeoff below home"): _TAKEOFF_BELOW_HOME,
    ("px4", "what the vehicle said after the takeoff below home"): _TAKEOFF_BELOW_HOME,
}

ARDUCOPTER_MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9,
                    "BRAKE": 17}
PX4_MODES = {"POSCTL": (3, 0), "AUTO.LOITER": (4, 3), "AUTO.TAKEOFF": (4, 2), "AUTO.LAND": (4, 6),
             "AUTO.RTL": (4, 5), "OFFBOARD": (6, 0), "STABILIZED": (7, 0)}
BOGUS_MODE = 99
TAKEOFF_BELOW_HOME = "NAV_TAKEOFF armed in OFFBOARD, param7 = home - 5 m (below home)"
HEIGHT_TOLERANCE_M = 1.0  # PX4 SIH's ground estimate drifts by up to about a metre between boots
# The personality as it imitates the firmware: its boot at the firmware's measured times, and PX4's
# own default stream rates (sitl-fleet's defaults are a boot of about a second and a lighter set of
# streams; EXPLAINED says why).
PERSONALITY_OPTIONS = ("--boot", "firmware", "--firmware-streams")
QUICK_ARM_TIMEOUT_S = 30.0

_IGNORE_ALL_BUT_POSITION = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                            | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                            | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                            | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
_INTEGER_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT16,
                  mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT32}


@dataclass
class Findings:
    """What one probe found: (part, item) -> value, in the order found, and notes."""

    values: dict[tuple[str, str], str] = field(default_factory=dict)
    streams: dict[str, dict[str, float]] = field(default_factory=dict)  # window -> message -> Hz
    version: str = "?"
    notes: list[str] = field(default_factory=list)

    def put(self, part: str, item: str, value: object) -> None:
        self.values[(part, item)] = str(value)


def _enum(enum: str, value: int, prefix: str) -> str:
    entry = mavlink.enums[enum].get(value)
    if entry is None or entry.name.endswith("_ENUM_END"):
        return str(value)
    return entry.name.removeprefix(prefix)


def result_name(result: int) -> str:
    if result == 9:  # newer than this pymavlink's common.xml
        return "COMMAND_UNSUPPORTED_MAV_FRAME"
    return _enum("MAV_RESULT", result, "MAV_RESULT_")


def capability_names(bits: int) -> str:
    names = [entry.name.removeprefix("MAV_PROTOCOL_CAPABILITY_")
             for value, entry in sorted(mavlink.enums["MAV_PROTOCOL_CAPABILITY"].items())
             if bits & value and not entry.name.endswith("ENUM_END") and value & (value - 1) == 0]
    return ", ".join(names) or "none"


def landed_name(state: int) -> str:
    return _enum("MAV_LANDED_STATE", state, "MAV_LANDED_STATE_")


def version_text(msg: mavlink.MAVLink_autopilot_version_message) -> str:
    """AUTOPILOT_VERSION's flight software version as ``major.minor.patch-type (git hash)``."""
    v = msg.flight_sw_version
    kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}.get(v & 0xFF, str(v & 0xFF))
    raw = bytes(msg.flight_custom_version).rstrip(b"\0")
    # ArduPilot sends the git hash as ASCII, PX4 its first bytes in binary.
    git = raw.decode("ascii") if raw.isascii() and raw.decode("ascii").isprintable() else raw.hex()
    return f"{v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}-{kind}" + (f" (git {git})" if git else "")


class Session:
    """A probing ground station on one vehicle's link: every message logged with its arrival time."""

    def __init__(self, family: str, sysid: int, boot_t0: float) -> None:
        self.family = family
        self.sysid = sysid
        self.boot_t0 = boot_t0
        self.log: list[tuple[float, mavlink.MAVLink_message]] = []
        self.latest: dict[str, mavlink.MAVLink_message] = {}
        self.statustexts: list[tuple[float, str]] = []
        self.link: Link | None = None
        self.hold_ned: tuple[float, float, float] | None = None  # PX4: the position setpoint streamed
        self.prearm_at_s: float | None = None  # since boot, the first SYS_STATUS with the pre-arm bit
        self._tasks: list[asyncio.Task[None]] = []

    async def open(self, url: str) -> None:
        self.link = await open_link(url, source_system=GCS_SYSID, source_component=GCS_COMPID,
                                    on_message=self._record)
        self._tasks.append(asyncio.create_task(self._heartbeats()))
        if self.family == "px4":
            self._tasks.append(asyncio.create_task(self._setpoints()))

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        if self.link is not None:
            await self.link.aclose()

    def _record(self, msg: mavlink.MAVLink_message) -> None:
        if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != 1:
            return
        now = time.monotonic()
        self.log.append((now, msg))
        self.latest[msg.get_type()] = msg
        if msg.get_type() == "STATUSTEXT":
            self.statustexts.append((now, msg.text))
        elif msg.get_type() == "SYS_STATUS" and self.prearm_at_s is None:
            bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
            if msg.onboard_control_sensors_present & bit and msg.onboard_control_sensors_health & bit:
                self.prearm_at_s = self.clock_s

    async def _heartbeats(self) -> None:
        heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      mavlink.MAV_STATE_ACTIVE, 3)
        while True:
            self.link.send(heartbeat)
            await asyncio.sleep(1.0)

    async def _setpoints(self) -> None:
        while True:
            if self.hold_ned is not None:
                n, e, d = self.hold_ned
                self.link.send(mavlink.MAVLink_set_position_target_local_ned_message(
                    int((time.monotonic() - self.boot_t0) * 1000) & 0xFFFFFFFF, self.sysid, 1,
                    mavlink.MAV_FRAME_LOCAL_NED, _IGNORE_ALL_BUT_POSITION, n, e, d, 0, 0, 0, 0, 0, 0, 0, 0))
            await asyncio.sleep(1.0 / SETPOINT_HZ)

    def hold_here(self, up_m: float = 0.0) -> None:
        """Stream a position setpoint at the vehicle's present LOCAL_POSITION_NED, ``up_m`` higher."""
        pos = self.latest.get("LOCAL_POSITION_NED")
        self.hold_ned = (pos.x, pos.y, pos.z - up_m) if pos is not None else (0.0, 0.0, -up_m)

    @property
    def clock_s(self) -> float:
        """The vehicle's own time since its boot (its newest time_boot_ms), s; before it sends one, the
        wall time since its process started. Boot times and durations are read on it: PX4 SIH in
        lock-step runs slower than the wall on a loaded machine, and sitl-fleet's clock starts only
        after its Python start-up."""
        stamp = self._vehicle_time_s()
        return stamp if stamp is not None else self.since_boot_s

    @property
    def since_boot_s(self) -> float:
        return time.monotonic() - self.boot_t0

    @property
    def armed(self) -> bool:
        hb = self.latest.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def height_m(self) -> float:
        """Height above home from GLOBAL_POSITION_INT.relative_alt, m (NaN before the first one)."""
        pos = self.latest.get("GLOBAL_POSITION_INT")
        return pos.relative_alt / 1000.0 if pos is not None else math.nan

    def mode(self) -> str:
        hb = self.latest.get("HEARTBEAT")
        if hb is None:
            return "?"
        if self.family == "ardupilot":
            return next((n for n, v in ARDUCOPTER_MODES.items() if v == hb.custom_mode), str(hb.custom_mode))
        main, sub = (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
        return next((n for n, v in PX4_MODES.items() if v == (main, sub) or (v == (main, 0) and main != 4)),
                    f"{main}.{sub}")

    async def mode_now(self) -> str:
        """The mode of the next HEARTBEAT (the last one may be a second old)."""
        def is_heartbeat(m: mavlink.MAVLink_message) -> bool:
            return m.get_type() == "HEARTBEAT" and m.get_srcSystem() == self.sysid and m.get_srcComponent() == 1
        with contextlib.suppress(asyncio.TimeoutError, TimeoutError):
            await self.link.wait_for(is_heartbeat, 2.5)
        return self.mode()

    async def wait_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            await asyncio.sleep(0.05)
        return True

    async def command(self, command: int, *params: float, timeout_s: float = COMMAND_TIMEOUT_S) -> str:
        """One COMMAND_LONG, no retries; the result of its final ACK, or "no ACK"."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))

        def is_ack(m: mavlink.MAVLink_message) -> bool:
            return (m.get_type() == "COMMAND_ACK" and m.command == command and m.get_srcSystem() == self.sysid
                    and m.result != mavlink.MAV_RESULT_IN_PROGRESS)

        ack = self.link.wait_for(is_ack, timeout_s)
        self.link.send(mavlink.MAVLink_command_long_message(self.sysid, 1, command, 0, *p))
        try:
            return result_name((await ack).result)
        except (asyncio.TimeoutError, TimeoutError):
            return "no ACK"

    async def set_mode(self, name: str) -> str:
        if self.family == "ardupilot":
            custom = ARDUCOPTER_MODES.get(name, BOGUS_MODE)
            return await self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom)
        main, sub = PX4_MODES.get(name, (BOGUS_MODE, 0))
        return await self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    async def arm(self, arm: bool = True, *, force: bool = False) -> str:
        return await self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                                  FORCE_MAGIC if force else 0.0)

    async def takeoff(self, param7: float) -> str:
        return await self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, param7)

    async def param(self, name: str) -> str:
        """PARAM_REQUEST_READ by name: ``value (TYPE)``, or "absent" when no PARAM_VALUE answers."""
        def is_value(m: mavlink.MAVLink_message) -> bool:
            return m.get_type() == "PARAM_VALUE" and m.param_id == name
        reply = self.link.wait_for(is_value, PARAM_TIMEOUT_S)
        self.link.send(mavlink.MAVLink_param_request_read_message(self.sysid, 1, name.encode(), -1))
        try:
            msg = await reply
        except (asyncio.TimeoutError, TimeoutError):
            return "absent"
        kind = _enum("MAV_PARAM_TYPE", msg.param_type, "MAV_PARAM_TYPE_")
        if msg.param_type in _INTEGER_TYPES:
            # PX4 sends integers byte-wise in the float; ArduPilot casts them.
            value = (struct.unpack("<i", struct.pack("<f", msg.param_value))[0] if self.family == "px4"
                     else int(msg.param_value))
            return f"{value} ({kind})"
        return f"{msg.param_value:.6g} ({kind})"

    async def request_message(self, message_id: int) -> str:
        return await self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, message_id)

    async def set_interval(self, name: str, hz: float) -> str:
        msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
        return await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    async def rates(self, window_s: float = STREAM_WINDOW_S) -> dict[str, float]:
        """Messages per second of each type over the next ``window_s`` of the vehicle's own time.

        Counted on the vehicle's clock (``time_boot_ms``), not the wall's: PX4 SIH runs lock-step
        and, on a loaded machine, slower than real time, sending fewer messages per wall second but
        as many per second of its own. Waits at most :data:`RATE_WALL_LIMIT` windows of wall time;
        a vehicle that sends no timestamp is counted on the wall clock.
        """
        start = len(self.log)
        wall0 = time.monotonic()
        t0 = self._vehicle_time_s()
        while time.monotonic() - wall0 < RATE_WALL_LIMIT * window_s:
            await asyncio.sleep(0.05)
            t = self._vehicle_time_s()
            if t is None:  # no timestamp yet: the wall's window
                if time.monotonic() - wall0 >= window_s:
                    break
            elif t0 is None:
                t0 = t
            elif t - t0 >= window_s:
                break
        end = len(self.log)
        t = self._vehicle_time_s()
        span_s = t - t0 if t is not None and t0 is not None and t > t0 else time.monotonic() - wall0
        counts: dict[str, int] = defaultdict(int)
        for _t, msg in self.log[start:end]:
            counts[msg.get_type()] += 1
        return {name: n / span_s for name, n in sorted(counts.items())}

    def _vehicle_time_s(self) -> float | None:
        """The vehicle time (s) of the newest logged message that carries ``time_boot_ms``."""
        for _t, msg in reversed(self.log):
            stamp = getattr(msg, "time_boot_ms", None)
            if isinstance(stamp, int):
                return stamp / 1000.0
        return None

    def texts_since(self, t: float) -> list[str]:
        return [text for when, text in self.statustexts if when >= t]


async def _boot_to_armable(s: Session, f: Findings) -> bool:
    """Arm every ARM_RETRY_S in the external mode until accepted; record the pre-arm bit's time too."""
    first = None
    deadline = time.monotonic() + ARMABLE_TIMEOUT_S
    accepted = False
    attempts = 0
    while time.monotonic() < deadline:
        if s.family == "px4" and s.mode() != "OFFBOARD":
            await s.set_mode("OFFBOARD")
        elif s.family == "ardupilot" and s.mode() != "GUIDED":
            await s.set_mode("GUIDED")
        attempted_at = time.monotonic()
        result = await s.arm()
        attempts += 1
        if first is None:
            first = result
            texts = s.texts_since(attempted_at)
            f.put("c", "arm on the ground, first attempt", result)
            f.put("d", "first arm attempt after boot, s", f"{s.clock_s:.1f}")
            if texts and result != "ACCEPTED":
                f.notes.append(f"first arm refused with: {texts[0]!r}")
        if result == "ACCEPTED":
            f.put("d", "boot to first accepted arm, s",
                  f"{s.clock_s:.1f}" if attempts > 1 else f"≤ {s.clock_s:.1f} (first attempt)")
            accepted = True
            break
        await asyncio.sleep(max(0.0, ARM_RETRY_S - (time.monotonic() - attempted_at)))
    if not accepted:
        f.put("d", "boot to first accepted arm, s", f"not within {ARMABLE_TIMEOUT_S:.0f} s")
    f.put("d", ARM_ATTEMPTS, attempts)
    status = s.latest.get("SYS_STATUS")
    if status is not None:
        bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        f.put("d", "SYS_STATUS pre-arm bit present/enabled/healthy just after the accepted arm",
              "/".join(str(int(bool(x & bit))) for x in (status.onboard_control_sensors_present,
                                                        status.onboard_control_sensors_enabled,
                                                        status.onboard_control_sensors_health)))
    f.put("d", "boot to SYS_STATUS pre-arm bit, s", f"{s.prearm_at_s:.1f}" if s.prearm_at_s is not None
          else "never set")
    return accepted


def _landed_sequence(s: Session, t0: float, t1: float) -> str:
    states: list[str] = []
    for t, msg in s.log:
        if t0 <= t <= t1 and msg.get_type() == "EXTENDED_SYS_STATE":
            name = landed_name(msg.landed_state)
            if not states or states[-1] != name:
                states.append(name)
    return " → ".join(states) if states else "no EXTENDED_SYS_STATE"


async def _external_mode_on_ground(s: Session) -> str:
    """Into GUIDED (ArduCopter) or OFFBOARD after the prestream (PX4); the mode change's result."""
    if s.family == "ardupilot":
        return await s.set_mode("GUIDED")
    s.hold_here()
    await asyncio.sleep(OFFBOARD_PRESTREAM_S)
    return await s.set_mode("OFFBOARD")


async def _fly(s: Session, f: Findings) -> None:
    """Self-disarm on the ground, a takeoff with the in-air commands, a landing; then forced disarm in flight."""
    px4 = s.family == "px4"
    external = "OFFBOARD" if px4 else "GUIDED"
    home = s.latest.get("HOME_POSITION")
    home_amsl_m = home.altitude / 1000.0 if home is not None else s.latest["GLOBAL_POSITION_INT"].alt / 1000.0
    # ArduCopter's param7 is the height above home; PX4's is AMSL (NaN: MIS_TAKEOFF_ALT).
    above = (lambda h: home_amsl_m + h) if px4 else (lambda h: h)

    armed_at = s.clock_s
    await asyncio.sleep(1.5)
    state = s.latest.get("EXTENDED_SYS_STATE")
    f.put("d", "landed state 1.5 s after arming on the ground" + (" (OFFBOARD, hold setpoint at ground level)"
                                                                  if px4 else " (GUIDED)"),
          landed_name(state.landed_state) if state is not None else "no EXTENDED_SYS_STATE")
    disarmed = await s.wait_until(lambda: not s.armed, SELF_DISARM_TIMEOUT_S)
    f.put("d", "armed on the ground, disarms itself after, s",
          f"{s.clock_s - armed_at:.1f}" if disarmed else f"not within {SELF_DISARM_TIMEOUT_S:.0f} s")
    if not disarmed:
        f.put("c", "armed on the ground: disarm without force", await s.arm(False))
        await asyncio.sleep(0.5)
        if s.armed:
            f.put("c", "armed on the ground: disarm with force", await s.arm(False, force=True))
        await s.wait_until(lambda: not s.armed, 3.0)

    f.put("c", f"mode change to {external} on the ground" + (" after the 1 s prestream" if px4 else ""),
          await _external_mode_on_ground(s))
    flight_t0, flight_clock0 = time.monotonic(), s.clock_s
    f.put("c", f"arm on the ground in {external}" + (", NAV_TAKEOFF at once" if px4 else ""), await s.arm())
    if px4:
        below_at = time.monotonic()
        f.put("c", TAKEOFF_BELOW_HOME, await s.takeoff(home_amsl_m - 5.0))
        f.put("c", "mode after the takeoff below home", await s.mode_now())
        await asyncio.sleep(5.0)
        f.put("d", "height above home 5 s after the takeoff below home, m", f"{s.height_m:.1f}")
        # Not the arm's (arriving late) nor PX4's logger announcing a new log file.
        texts = [t for t in s.texts_since(below_at) if not t.startswith(("Armed", "[logger]"))]
        # Stripped: PX4 ends a text that is also an event with a tab.
        f.put("d", "what the vehicle said after the takeoff below home", repr(texts[0].strip()) if texts
              else "nothing")
        if s.height_m < TAKEOFF_HEIGHT_M - 0.5:
            # PX4 "Already higher than takeoff altitude": it stays on the ground, or hops up and
            # lands, or climbs late and loiters. Land it, then a takeoff above home.
            await s.wait_until(lambda: not s.armed, 5.0)
            f.put("d", "landed states in the 10 s after the takeoff below home",
                  _landed_sequence(s, below_at, time.monotonic()))
            if s.armed:
                await s.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
                await s.wait_until(lambda: not s.armed, LANDING_TIMEOUT_S)
            await _external_mode_on_ground(s)
            await s.arm()
            flight_t0, flight_clock0 = time.monotonic(), s.clock_s
            f.put("c", "NAV_TAKEOFF armed, param7 = home + 5 m", await s.takeoff(above(TAKEOFF_HEIGHT_M)))
        target = TAKEOFF_HEIGHT_M - 0.5
    else:
        f.put("c", "NAV_TAKEOFF armed in GUIDED, param7 = 5 m", await s.takeoff(TAKEOFF_HEIGHT_M))
        target = TAKEOFF_HEIGHT_M - 0.5
    await asyncio.sleep(0.5)
    f.put("c", "mode after the takeoff command", await s.mode_now())
    climbed = await s.wait_until(lambda: s.height_m >= target, CLIMB_TIMEOUT_S)
    f.put("d", f"takeoff: time to {target:g} m above home, s",
          f"{s.clock_s - flight_clock0:.1f}" if climbed else f"not within {CLIMB_TIMEOUT_S:.0f} s")
    if px4:
        await asyncio.sleep(2.0)  # AUTO.TAKEOFF hands over to AUTO.LOITER at the takeoff altitude
        f.put("d", "mode once the takeoff is done", await s.mode_now())
        f.put("d", "height above home once the takeoff is done, m", f"{s.height_m:.1f}")
    else:
        await asyncio.sleep(1.0)
    f.put("c", "in the air: NAV_TAKEOFF again", await s.takeoff(above(TAKEOFF_HEIGHT_M + 2.0)))
    f.put("c", "in the air: arm again", await s.arm())
    if px4:
        s.hold_here()
        f.put("c", "in the air: mode change to AUTO.LOITER", await s.set_mode("AUTO.LOITER"))
        f.put("c", "in the air: mode change to OFFBOARD (setpoints streaming)", await s.set_mode("OFFBOARD"))
    else:
        f.put("c", "in the air: mode change to LOITER", await s.set_mode("LOITER"))
        f.put("c", "in the air: mode change to GUIDED", await s.set_mode("GUIDED"))
    f.put("c", "in the air: mode change to an unknown mode", await s.set_mode("BOGUS"))
    f.put("c", "in the air: disarm without force", await s.arm(False))
    await s.mode_now()
    f.put("c", "in the air: still armed after that disarm", "yes" if s.armed else "no")
    f.put("c", "in the air: NAV_LAND", await s.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan,
                                                       math.nan, math.nan))
    landed = await s.wait_until(lambda: not s.armed, LANDING_TIMEOUT_S)
    f.put("d", "arming to disarmed after the NAV_LAND, s", f"{s.clock_s - flight_clock0:.1f}" if landed
          else f"not within {LANDING_TIMEOUT_S:.0f} s")
    await asyncio.sleep(0.5)
    f.put("d", "landed states, arm to disarm after landing", _landed_sequence(s, flight_t0, time.monotonic()))
    f.put("d", "mode after landing", await s.mode_now())

    # Second flight, only to disarm it in the air with force (it falls: the end of the probe).
    await _external_mode_on_ground(s)
    if await s.arm() != "ACCEPTED":
        f.put("c", "in the air: disarm with force", "not reached (re-arm refused)")
        return
    second = await s.takeoff(math.nan if px4 else TAKEOFF_HEIGHT_M)
    if px4:
        f.put("c", "NAV_TAKEOFF armed in OFFBOARD, param7 NaN (MIS_TAKEOFF_ALT)", second)
    if not await s.wait_until(lambda: s.height_m >= 2.0, CLIMB_TIMEOUT_S):
        f.put("c", "in the air: disarm with force", "not reached (no climb)")
        return
    f.put("c", "in the air: disarm with force", await s.arm(False, force=True))
    await s.mode_now()
    f.put("c", "in the air: still armed after the forced disarm", "yes" if s.armed else "no")


async def probe(family: str, url: str, sysid: int, boot_t0: float, *, quick: bool = False) -> Findings:
    """Run the probe's sequence on one vehicle; ``quick``: streams and a few parameters only."""
    f = Findings()
    s = Session(family, sysid, boot_t0)
    await s.open(url)
    try:
        def is_heartbeat(m: mavlink.MAVLink_message) -> bool:
            return (m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid and m.get_srcComponent() == 1
                    and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID)
        heartbeat = await s.link.wait_for(is_heartbeat, 30.0)
        f.put("a", "first HEARTBEAT after process start, s", f"{s.since_boot_s:.1f}")
        f.put("a", "HEARTBEAT autopilot", _enum("MAV_AUTOPILOT", heartbeat.autopilot, "MAV_AUTOPILOT_"))
        f.streams["by default"] = await s.rates()
        for name, hz in REQUESTED_STREAMS_HZ.items():
            f.put("a", f"SET_MESSAGE_INTERVAL {name} {hz:g} Hz", await s.set_interval(name, hz))
        await asyncio.sleep(SETTLE_S)
        f.streams["after the requests"] = await s.rates()
        for name in QUICK_PARAMETERS[family] if quick else PARAMETERS[family]:
            f.put("b", name, await s.param(name))
        if quick:
            if family == "px4":
                await _quick_takeoff_below_home(s, f)
            return f
        version_at = len(s.log)
        f.put("a", "REQUEST_MESSAGE AUTOPILOT_VERSION",
              await s.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
        await asyncio.sleep(0.3)
        versions = [m for _t, m in s.log[version_at:] if m.get_type() == "AUTOPILOT_VERSION"]
        f.version = version_text(versions[0]) if versions else "no AUTOPILOT_VERSION"
        f.put("a", "AUTOPILOT_VERSION capabilities",
              capability_names(versions[0].capabilities) if versions else "no AUTOPILOT_VERSION")
        f.put("a", "REQUEST_MESSAGE GPS_GLOBAL_ORIGIN",
              await s.request_message(mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN))
        f.put("a", "REQUEST_MESSAGE HOME_POSITION", await s.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION))
        for name, hz in EXTRA_STREAMS_HZ.items():
            await s.set_interval(name, hz)

        f.put("c", "unknown command id (65123)", await s.command(UNKNOWN_COMMAND))
        f.put("c", "unknown command id (65123) with COMMAND_INT", await _command_int(s, UNKNOWN_COMMAND))
        f.put("c", "on the ground: mode change to an unknown mode", await s.set_mode("BOGUS"))
        if family == "px4":
            f.put("c", "on the ground: mode change to OFFBOARD, no setpoints yet", await s.set_mode("OFFBOARD"))
            f.put("c", "on the ground: mode change to AUTO.LOITER", await s.set_mode("AUTO.LOITER"))
            f.put("c", "on the ground: mode change to POSCTL", await s.set_mode("POSCTL"))
        else:
            f.put("c", "on the ground: mode change to LOITER", await s.set_mode("LOITER"))
            f.put("c", "on the ground: mode change to STABILIZE", await s.set_mode("STABILIZE"))
        f.put("c", "on the ground: disarm while disarmed", await s.arm(False))
        external = "OFFBOARD after the 1 s prestream" if family == "px4" else "GUIDED"
        f.put("c", f"on the ground: mode change to {external}",
              await _external_mode_on_ground(s))
        f.put("c", "NAV_TAKEOFF on the ground, disarmed, in the external mode",
              await s.takeoff(s.latest["GLOBAL_POSITION_INT"].alt / 1000.0 + TAKEOFF_HEIGHT_M if family == "px4"
                              else TAKEOFF_HEIGHT_M))
        await asyncio.sleep(0.5)
        f.put("c", "mode after that NAV_TAKEOFF", await s.mode_now())
        armable = await _boot_to_armable(s, f)
        f.streams["once armable"] = await s.rates(WINDOWS_S["once armable"])
        if armable:
            await _fly(s, f)
    finally:
        await s.close()
    said: list[str] = []
    for when, text in s.statustexts:
        line = f"{when - boot_t0:.0f} s: {text.strip()}"
        if text.strip() not in {x.split(": ", 1)[1] for x in said}:
            said.append(line)
    if said and not quick:
        f.notes.append("said (STATUSTEXT, first time each, s after boot): " + "; ".join(
            f"`{x}`" for x in said[:40]) + (f"; and {len(said) - 40} more" if len(said) > 40 else ""))
    return f


async def _quick_takeoff_below_home(s: Session, f: Findings) -> None:
    """PX4: OFFBOARD after the prestream, arm (retried until armable), NAV_TAKEOFF below home at once."""
    await _external_mode_on_ground(s)
    deadline = time.monotonic() + QUICK_ARM_TIMEOUT_S
    while time.monotonic() < deadline:
        if s.mode() != "OFFBOARD":
            await s.set_mode("OFFBOARD")
        if await s.arm() == "ACCEPTED":
            break
        await asyncio.sleep(1.0)
    else:
        f.put("c", TAKEOFF_BELOW_HOME, f"not armable within {QUICK_ARM_TIMEOUT_S:.0f} s")
        return
    home = s.latest.get("HOME_POSITION")
    home_amsl_m = home.altitude / 1000.0 if home is not None else s.latest["GLOBAL_POSITION_INT"].alt / 1000.0
    f.put("c", TAKEOFF_BELOW_HOME, await s.takeoff(home_amsl_m - 5.0))


async def _command_int(s: Session, command: int) -> str:
    def is_ack(m: mavlink.MAVLink_message) -> bool:
        return m.get_type() == "COMMAND_ACK" and m.command == command and m.get_srcSystem() == s.sysid
    ack = s.link.wait_for(is_ack, COMMAND_TIMEOUT_S)
    s.link.send(mavlink.MAVLink_command_int_message(s.sysid, 1, mavlink.MAV_FRAME_GLOBAL, command, 0, 0,
                                                    0, 0, 0, 0, 0, 0, 0))
    try:
        return result_name((await ack).result)
    except (asyncio.TimeoutError, TimeoutError):
        return "no ACK"


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def personality(family: str, *, sysid: int, home: Home, log_dir: Path):
    """``sitl-fleet --count 1 --autopilot FAMILY`` on free ports; yields (url, start time). Always reaped."""
    udp, tcp = _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_STREAM)
    argv = [sys.executable, "-m", "sitl_sim", "--count", "1", "--autopilot", family, *PERSONALITY_OPTIONS,
            "--base-port", str(udp),
            "--tcp-base-port", str(tcp), "--sysid-base", str(sysid),
            "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_m}", "--speedup", "1"]
    log = (log_dir / f"sitl-fleet-{family}.log").open("w")
    started = time.monotonic()
    process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=log, text=True,
                               cwd=ROOT)
    try:
        deadline = time.monotonic() + PERSONALITY_START_TIMEOUT_S
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                raise RuntimeError(f"sitl-fleet exited with {process.wait()}: see {log.name}")
            if line.startswith("sitl-fleet:"):
                break
        url = f"tcp:127.0.0.1:{tcp}" if family == "ardupilot" else f"udpout:127.0.0.1:{udp}"
        yield url, started
    finally:
        reap(process)
        log.close()


@dataclass
class FamilyResult:
    family: str
    firmware: Findings
    personality: Findings
    firmware_url: str
    wall_s: float


def probe_family_pair(families: Sequence[str], *, quick: bool = False, home: Home = DEFAULT_HOME) -> list[FamilyResult]:
    """Start each family's firmware and personality, probe all of them at once, stop them."""
    with PeerSet() as peers, tempfile.TemporaryDirectory(prefix="fidelity-") as tmp, contextlib.ExitStack() as stack:
        jobs = []
        for family in families:
            fw_t0 = time.monotonic()
            (peer,) = (peers.arducopter(1, homes=[home], sysids=[1]) if family == "ardupilot"
                       else peers.px4(1, homes=[home]))
            url, pers_t0 = stack.enter_context(personality(family, sysid=peer.sysid, home=home, log_dir=Path(tmp)))
            jobs.append((family, peer, fw_t0, url, pers_t0))

        async def run_all() -> list[tuple[Findings, Findings, float]]:
            async def pair(family: str, peer, fw_t0: float, url: str, pers_t0: float):
                t0 = time.monotonic()
                fw, pers = await asyncio.gather(probe(family, peer.url, peer.sysid, fw_t0, quick=quick),
                                                probe(family, url, peer.sysid, pers_t0, quick=quick))
                return fw, pers, time.monotonic() - t0
            return await asyncio.gather(*(pair(*job) for job in jobs))

        results = asyncio.run(run_all())
        return [FamilyResult(family=job[0], firmware=fw, personality=pers, firmware_url=job[1].url, wall_s=wall)
                for job, (fw, pers, wall) in zip(jobs, results)]


PART_TITLES = {
    "a": "Messages and streams",
    "b": "Parameters a ground station reads",
    "c": "Command results (COMMAND_ACK)",
    "d": "Boot, arming and the landed-state sequence",
}
FAMILY_TITLES = {"ardupilot": "ArduCopter", "px4": "PX4"}


def _same_rate(a: float | None, b: float | None, window_s: float) -> bool:
    """Within 25 %, 0.3/s, or one message of the window (a 1 Hz stream shows 1 or 2 in 2 s, by its phase)."""
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= max(0.3, 0.25 * max(a, b), 1.0 / window_s + 1e-9)


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def _same_value(part: str, item: str, a: str, b: str) -> bool:
    """Whether two findings agree: times within 25 % (2 s), heights within HEIGHT_TOLERANCE_M, attempt
    counts within one, anything else exactly (the words around a number must match too)."""
    if part == "a" and item.startswith("first HEARTBEAT"):
        return True  # a process start time, not a behaviour
    if part == "d":
        (x, rest_a), (y, rest_b) = _number_in(a), _number_in(b)
        if x is not None and y is not None and rest_a == rest_b:
            if item.endswith(", s"):
                return abs(x - y) <= max(2.0, 0.25 * max(abs(x), abs(y)))
            if item.endswith(", m"):
                return abs(x - y) <= HEIGHT_TOLERANCE_M
            if item == ARM_ATTEMPTS:
                return abs(x - y) <= 1
    return a == b


def _number_in(text: str) -> tuple[float | None, str]:
    """The first number in ``text`` and the text around it."""
    match = _NUMBER.search(text)
    if match is None:
        return None, text
    return float(match.group()), text[:match.start()] + "#" + text[match.end():]


def _hz(rate: float | None) -> str:
    return "–" if rate is None else f"{rate:.1f}"


def _verdict(key: tuple[str, str], same: bool) -> str:
    if same:
        return "same"
    return "explained" if key in EXPLAINED else "**different**"


def render_family(r: FamilyResult) -> tuple[list[str], list[tuple[tuple[str, str], str]]]:
    """The Markdown of one family's tables, and its differences."""
    title = FAMILY_TITLES[r.family]
    lines = [f"## {title}", "", f"Firmware: {r.firmware.version}, on `{r.firmware_url}`. "
             f"Personality: `sitl-fleet --autopilot {r.family}`, {r.personality.version}. "
             f"Probe wall time {r.wall_s:.0f} s.", ""]
    differences = []
    windows = [w for w in ("by default", "after the requests", "once armable")
               if w in r.firmware.streams or w in r.personality.streams]
    lines += [f"### {PART_TITLES['a']}", "",
              "Messages per second of the vehicle's own time (its time_boot_ms; the wall's for a vehicle that "
              f"sends none), over {STREAM_WINDOW_S:g} s of it ({WINDOWS_S['once armable']:g} s once armable), "
              "firmware / personality; – for none.",
              "",
              "| message | " + " | ".join(windows) + " | same |", "|---|" + "---|" * len(windows) + "---|"]
    names = sorted(set().union(*(r.firmware.streams.get(w, {}).keys() | r.personality.streams.get(w, {}).keys()
                                 for w in windows)))
    for name in names:
        cells, differing = [], []
        for window in windows:
            a, b = r.firmware.streams.get(window, {}).get(name), r.personality.streams.get(window, {}).get(name)
            cells.append(f"{_hz(a)} / {_hz(b)}")
            if not _same_rate(a, b, WINDOWS_S[window]):
                differing.append(f"{window} {_hz(a)} / {_hz(b)}")
        key = (r.family, f"stream {name}")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {_verdict(key, not differing)} |")
        if differing:
            differences.append((key, f"{title}, stream {name} (firmware / personality, per s): "
                                + "; ".join(differing)))
    lines.append("")
    for part in ("a", "b", "c", "d"):
        items = [key for key in {**r.firmware.values, **r.personality.values} if key[0] == part]
        if not items:
            continue
        if part != "a":
            lines += [f"### {PART_TITLES[part]}", ""]
        lines += ["| item | firmware | personality | same |", "|---|---|---|---|"]
        for key in items:
            a = r.firmware.values.get(key, "not reached")
            b = r.personality.values.get(key, "not reached")
            same = _same_value(part, key[1], a, b)
            lines.append(f"| {key[1]} | {a} | {b} | {_verdict((r.family, key[1]), same)} |")
            if not same:
                differences.append(((r.family, key[1]), f"{title}, {key[1]}: {a} on the firmware, {b} on the "
                                                         "personality"))
        lines.append("")
    for who, findings in (("firmware", r.firmware), ("personality", r.personality)):
        for note in findings.notes:
            lines.append(f"- {who}: {note}")
    if r.firmware.notes or r.personality.notes:
        lines.append("")
    return lines, differences


def render(results: Sequence[FamilyResult], command: str) -> str:
    """The whole report, ``docs/autopilot-fidelity.md``."""
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = ["# Autopilot fidelity: our personalities beside the firmware", "",
             f"Generated by `{command}` on {now} ({platform.system()} {platform.machine()}); do not edit, "
             "run it again. Each family's firmware (`../shared/peers`, started by `benchmarks.peers`) and "
             f"our personality of it (`sitl-fleet --count 1 --autopilot FAMILY {' '.join(PERSONALITY_OPTIONS)}`) "
             "were probed at the same time, "
             "at speed-up 1 and the same home, with the same sequence (`benchmarks/autopilot_fidelity.py`): "
             "connect as a ground station (HEARTBEAT at 1 Hz, system 255), count the streams, ask for "
             "LOCAL_POSITION_NED 20 Hz, ATTITUDE 10 Hz, GLOBAL_POSITION_INT 5 Hz and SYS_STATUS 1 Hz, read "
             "the parameters, send commands on the ground, arm until accepted, wait for the self-disarm, "
             "take off, command in the air, land, and take off once more to disarm in the air with force. "
             "Rates count as the same within 25 % (0.3/s), times within 25 % (2 s), heights within "
             f"{HEIGHT_TOLERANCE_M:g} m, arm attempts within one. A difference the personality has on purpose is "
             "*explained*: the reason (kept beside the probe in `benchmarks/autopilot_fidelity.py`, `EXPLAINED`) "
             "is in the last section.", "",
             "The personality's options:", "",
             "- `--boot firmware` boots at the firmware's measured times (ArduCopter: GPS 3D fix 10 s, EKF origin "
             "20 s and only then LOCAL_POSITION_NED, pre-arm bit 23.5 s, armable 42 s; PX4 SIH: armable 4.2 s), "
             "with its messages (`sitl_sim/boot.py`). Without it, `sitl-fleet` boots in the same order within "
             "about a second (ArduCopter: fix 0.5 s, origin and armable 1 s; PX4: armable 1 s), so that tests "
             "and demos do not wait 40 s; `--boot instant` is ready at once.",
             "- `--firmware-streams` streams what the PX4 personality builds at PX4's own default rates "
             "(capped at the 40 Hz autopilot loop). Without it, a PX4 vehicle streams a lighter set (about 50 "
             "messages a second: LOCAL_POSITION_NED 20 Hz, ATTITUDE 10 Hz, GLOBAL_POSITION_INT 5 Hz, SYS_STATUS, "
             "EXTENDED_SYS_STATE and GPS_RAW_INT 1 Hz, ...), a third of PX4's, which a 250-vehicle fleet can "
             "afford; a ground station asks for what it needs anyway (ours does). ArduCopter streams only "
             "HEARTBEAT unasked either way, as the firmware.", "",
             "How to read it:", "",
             "- The probe's schedule is the same for both, not its timing: a parameter the vehicle lacks costs "
             f"{PARAM_TIMEOUT_S:g} s of waiting, so a vehicle reaches its first arm attempt when the probe gets "
             "there. Where that first attempt is accepted, the time is an upper bound (≤); the pre-arm "
             "bit's time is the better measure of when it became armable (PX4 never sets that bit).",
             "- STATUSTEXT, PARAM_VALUE and TIMESYNC counted in a window are one-off messages (boot texts, "
             "parameters the firmware sets itself, time sync), not streams.",
             "- Heights are GLOBAL_POSITION_INT.relative_alt; PX4 SIH's ground estimate drifts by up to a "
             "metre or two, so a PX4 on the ground may show -1.7 m.",
             "- The firmware is not deterministic where it is undecided: PX4 after a NAV_TAKEOFF below home "
             "(\"Already higher than takeoff altitude\") stayed on the ground in one run, hopped up and landed "
             "in another, and climbed late in a third; and armed in OFFBOARD on a hold setpoint at ground "
             "level it sometimes detects a takeoff, refuses to disarm (\"not landed\") and never disarms "
             "itself.", ""]
    all_differences = []
    for r in results:
        body, differences = render_family(r)
        lines += body
        all_differences += differences
    explained = [(key, text) for key, text in all_differences if key in EXPLAINED]
    unexplained = [text for key, text in all_differences if key not in EXPLAINED]
    lines += ["## Every difference", "",
              f"{len(all_differences)} differences: {len(explained)} explained (the personality differs on "
              f"purpose, and why), {len(unexplained)} not.", ""]
    if unexplained:
        lines += ["### Not explained", ""] + [f"{k}. {text}" for k, text in enumerate(unexplained, 1)] + [""]
    if explained:
        lines += ["### Explained", ""] + [f"{k}. {text}. *Why:* {EXPLAINED[key]}"
                                         for k, (key, text) in enumerate(explained, 1)] + [""]
    probed = {r.family for r in results}
    unused = [key for key in EXPLAINED if key[0] in probed and key not in dict(all_differences)]
    if unused:
        lines += ["Explanations kept for differences this run did not show (the firmware varies, or they are "
                  "fixed): " + "; ".join(f"{FAMILY_TITLES[f]} {item}" for f, item in unused) + ".", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Probe real autopilots and our personalities of them with the "
                                                 "same sequence; write the differences.")
    parser.add_argument("--family", choices=(*FAMILIES, "both"), default="both")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="the Markdown report to write")
    args = parser.parse_args(argv)
    families = FAMILIES if args.family == "both" else (args.family,)
    started = time.monotonic()
    try:
        results = probe_family_pair(families)
    except (PeerNotFound, PeerStartError) as exc:
        print(f"autopilot_fidelity: {exc}", file=sys.stderr)
        return 2
    command = "python -m benchmarks.autopilot_fidelity " + shlex.join(
        (["--family", args.family] if args.family != "both" else [])
        + (["--output", str(args.output)] if args.output != DEFAULT_OUTPUT else []))
    args.output.write_text(render(results, command.strip()))
    print(f"autopilot_fidelity: wrote {args.output} in {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
