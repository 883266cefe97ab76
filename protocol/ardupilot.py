"""ArduCopter's facts, as the SITL's ArduCopter personality and the ground station's ArduPilot
adapter rely on them.

Modes: the dialect's COPTER_MODE numbers (:mod:`protocol.modes`). GUIDED flies the ground
station's targets; a velocity or acceleration target stops after GUID_TIMEOUT. The GCS
failsafe watches the HEARTBEAT of system MAV_GCS_SYSID (SYSID_MYGCS before 4.7) and fires
after FS_GCS_TIMEOUT without one, if FS_GCS_ENABLE is set (the firmware ships it off). Refused arm, disarm or takeoff: MAV_RESULT_FAILED. Integers ride C-cast in PARAM_VALUE.
On a GCS link ArduCopter sends only HEARTBEAT until streams are asked for, with
MAV_CMD_SET_MESSAGE_INTERVAL (4.0 on) or REQUEST_DATA_STREAM groups (the SR0_* parameters);
its pre-arm check failures come as "PreArm: ..." STATUSTEXTs.
"""
from __future__ import annotations

import math

from protocol import modes
from protocol.autopilot_family import AutopilotFamily, ParamDefault, StreamGroup
from protocol.dialect import mavlink as M
from protocol.param_protocol import ParamEncoding

GUIDED_TIMEOUT = ParamDefault("GUID_TIMEOUT", 3.0)
"""Guided velocity/acceleration target timeout, s."""
GCS_FAILSAFE_TIMEOUT = ParamDefault("FS_GCS_TIMEOUT", 5.0)
"""GCS heartbeat loss before the GCS failsafe, s."""
GCS_SYSID = ParamDefault("MAV_GCS_SYSID", 255)
"""System id of the ground station whose HEARTBEAT holds the GCS failsafe off (SYSID_MYGCS before 4.7)."""
GCS_FAILSAFE_ACTION = ParamDefault("FS_GCS_ENABLE", 5)
"""The GCS failsafe's action: 5, land (the firmware ships 0, off; the simulated fleet lands a swarm
whose ground station is gone, see :mod:`sitl_sim.autopilot`)."""
MESSAGE_INTERVAL_SINCE = (4, 0, 0)
"""The first ArduPilot version that takes MAV_CMD_SET_MESSAGE_INTERVAL."""
PREARM_PREFIX = "PreArm:"
"""How the STATUSTEXTs of failed pre-arm checks begin."""
MAX_STREAM_RATE_HZ = 50.0
"""The highest REQUEST_DATA_STREAM rate taken."""


def _mode_from_set_mode(custom_mode: int) -> str:
    name = modes.copter_mode_name(custom_mode)
    if name not in modes.COPTER_MODES:
        raise ValueError(f"unknown ArduCopter mode number {custom_mode}")
    return name


def _mode_from_command(params: tuple[float, ...]) -> str:
    if not (math.isfinite(params[0]) and math.isfinite(params[1])):
        raise ValueError(f"DO_SET_MODE param1 and param2 must be numbers, got {params[0]!r}, {params[1]!r}")
    return _mode_from_set_mode(int(params[1]))


ARDUCOPTER = AutopilotFamily(
    name="ardupilot",
    label="ArduPilot",
    mav_autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA,
    boot_mode="STABILIZE",
    external_mode="GUIDED",
    land_mode="LAND",
    rtl_mode="RTL",
    mode_names=frozenset(modes.COPTER_MODES),
    custom_mode=modes.copter_mode_number,
    mode_name=modes.copter_mode_name,
    base_mode=modes.copter_base_mode,
    do_set_mode_params=modes.copter_do_set_mode_params,
    mode_from_set_mode=_mode_from_set_mode,
    mode_from_command=_mode_from_command,
    local_frames=frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                            M.MAV_FRAME_BODY_OFFSET_NED}),
    global_frames=frozenset({M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                             M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}),
    refused_result=M.MAV_RESULT_FAILED,
    sysid_param="MAV_SYSID",  # SYSID_THISMAV before 4.7
    tilt=ParamDefault("ANGLE_MAX", 3500.0),
    tilt_units_per_deg=100.0,
    setpoint_timeout=GUIDED_TIMEOUT,
    home_is_local_origin=False,
    param_encoding=ParamEncoding.C_CAST,
    # The firmware's bits (it sets no PARAM_ENCODE_* bit; ground stations know ArduPilot C-casts) less
    # MISSION_FLOAT/INT, FTP, SET_ATTITUDE_TARGET, TERRAIN, FLIGHT_TERMINATION, COMPASS_CALIBRATION,
    # MISSION_FENCE and MISSION_RALLY, which the personality does not do.
    capabilities=(M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                  | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                  | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2),
    flight_sw_version=(4 << 24) | (7 << 16),  # 4.7.0-dev (FIRMWARE_VERSION_TYPE_DEV), whose parameter names it has
    default_intervals_s={M.MAVLINK_MSG_ID_HEARTBEAT: 1.0},
    firmware_intervals_s={M.MAVLINK_MSG_ID_HEARTBEAT: 1.0},
    prearm_bit=True,
    stream_groups=(
        StreamGroup(stream_id=M.MAV_DATA_STREAM_EXTENDED_STATUS, rate_param="SR0_EXT_STAT",
                    message_ids=(M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                 M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)),
        StreamGroup(stream_id=M.MAV_DATA_STREAM_POSITION, rate_param="SR0_POSITION",
                    message_ids=(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)),
        StreamGroup(stream_id=M.MAV_DATA_STREAM_EXTRA1, rate_param="SR0_EXTRA1",
                    message_ids=(M.MAVLINK_MSG_ID_ATTITUDE,)),
        StreamGroup(stream_id=M.MAV_DATA_STREAM_EXTRA3, rate_param="SR0_EXTRA3",
                    message_ids=(M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                                 M.MAVLINK_MSG_ID_VFR_HUD)),
    ),
)
