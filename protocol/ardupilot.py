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
from protocol.autopilot_family import AdsbForwarding, AutopilotFamily, ParamDefault, StreamGroup
from protocol.dialect import mavlink as M
from protocol.mission import FENCE, FENCE_COMMANDS, MISSION, RALLY, RALLY_COMMANDS, MissionFacts
from protocol.param_protocol import ParamEncoding

FOLLOW_MODE = "FOLLOW"
"""Mode 23: flies after the GLOBAL_POSITION_INT or FOLLOW_TARGET of system FOLL_SYSID (FOLL_* parameters)."""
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


# The commands AP_Mission::mavlink_int_to_mission_cmd takes in a mission (others: MAV_MISSION_UNSUPPORTED).
_MISSION_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT,
    M.MAV_CMD_NAV_SPLINE_WAYPOINT, M.MAV_CMD_NAV_GUIDED_ENABLE, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_PAYLOAD_PLACE,
    M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_CONDITION_DELAY,
    M.MAV_CMD_CONDITION_CHANGE_ALT, M.MAV_CMD_CONDITION_DISTANCE, M.MAV_CMD_CONDITION_YAW, M.MAV_CMD_DO_JUMP,
    M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_SET_RELAY, M.MAV_CMD_DO_REPEAT_RELAY,
    M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_REPEAT_SERVO, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_DO_DIGICAM_CONFIGURE,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_DO_GRIPPER, M.MAV_CMD_DO_AUTOTUNE_ENABLE, M.MAV_CMD_DO_GUIDED_LIMITS, M.MAV_CMD_DO_WINCH,
    M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
})

ARDUCOPTER_MISSION = MissionFacts(
    # num_commands_max() and the fence and rally storage of the SITL board: "Only 650 / 70 / 46 items
    # are supported", as ArduCopter 4.7-dev SITL answers a MISSION_COUNT of 65000.
    max_items={MISSION: 650, FENCE: 70, RALLY: 46},
    frames=frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                      M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                      M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_FRAME_MISSION}),
    # MissionItemProtocol_Fence / _Rally take only their own commands.
    commands={MISSION: _MISSION_COMMANDS, FENCE: FENCE_COMMANDS, RALLY: RALLY_COMMANDS},
    refused_in_mission=frozenset(),
    upload_timeout_s=8.0,  # MissionItemProtocol::upload_timeout_ms
    rerequest_interval_s=1.0,  # wp_recv_timeout_ms (1000 + stream slowdown); 1.0 s measured
    timeout_result=M.MAV_MISSION_OPERATION_CANCELLED,
    timeout_text="Mission upload timeout",
    timeout_severity=M.MAV_SEVERITY_WARNING,
    capacity_text=True,
    busy_result=M.MAV_MISSION_DENIED,
    wrong_item_result=M.MAV_MISSION_INVALID_SEQUENCE,
    bad_request_result=M.MAV_MISSION_INVALID_SEQUENCE,  # measured; older sources send MAV_MISSION_ERROR
    bad_request_ends_download=False,
    count_before_bad_request=True,
    clear_all_types_result=M.MAV_MISSION_UNSUPPORTED,
    home_is_item_zero=True,
    atomic_upload=False,
    requests_legacy=True,
    download_int_frames=False,
    legacy_warning=("got MISSION_REQUEST; use MISSION_REQUEST_INT!", "got MISSION_ITEM; GCS should send MISSION_ITEM_INT"),
    complete_text="Flight plan received",
    mission_current_interval_s=None,
    fence_vertex_check_at_end=True,
    stateful_download=False,
    count_restarts_upload=True,
    unknown_type_result=M.MAV_MISSION_UNSUPPORTED,
    current_mission_mode=0,  # measured
)
"""ArduPilot's mission protocol (``libraries/GCS_MAVLink/MissionItemProtocol*.cpp``)."""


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
    mission=ARDUCOPTER_MISSION,
    unknown_param_error=False,  # a read or set of an unknown name goes unanswered (4.7-dev SITL)
    # AP_ADSB::send_adsb_vehicle, VEHICLE_TIMEOUT_MS, ADSB_LIST_MAX
    adsb_forwarding=AdsbForwarding(streamed=True, pass_interval_s=1.0, keep_s=5.0, list_max=25),
    # The firmware's bits (it sets no PARAM_ENCODE_* bit; ground stations know ArduPilot C-casts) less
    # FTP, SET_ATTITUDE_TARGET, TERRAIN, FLIGHT_TERMINATION and COMPASS_CALIBRATION, which the
    # personality does not do.
    capabilities=(M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                  | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                  | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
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
