"""PX4's facts, as the SITL's PX4 personality and the ground station's PX4 adapter rely on them.

Modes: :mod:`protocol.modes` (``custom_mode`` packs main and sub mode). OFFBOARD flies the
ground station's setpoints; PX4 takes it only while a setpoint stream (> 2 Hz) arrives and
leaves it COM_OF_LOSS_T after the stream stops. Refused arming: MAV_RESULT_TEMPORARILY_REJECTED,
as PX4's commander answers. Integers ride bytewise in PARAM_VALUE. On a GCS link PX4
streams telemetry unasked (its "normal" mode, intervals rounded) and ignores
REQUEST_DATA_STREAM. A COMMAND_INT outside its global frames is refused, whatever the
command, with MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME (measured on PX4 main, 2026).
"""
from __future__ import annotations

from protocol import modes
from protocol.autopilot_family import AdsbForwarding, AutopilotFamily, ParamDefault
from protocol.dialect import mavlink as M
from protocol.mission import FENCE, FENCE_COMMANDS, MISSION, RALLY, RALLY_COMMANDS, MissionFacts
from protocol.param_protocol import ParamEncoding

TAKEOFF_MODE = "AUTO.TAKEOFF"
LOITER_MODE = "AUTO.LOITER"
FOLLOW_MODE = "AUTO.FOLLOW_TARGET"
"""Follow-Me: flies after the FOLLOW_TARGET messages it hears (FLW_TGT_* parameters)."""
OFFBOARD_LOSS_TIMEOUT = ParamDefault("COM_OF_LOSS_T", 1.0)
"""Setpoint-stream loss before OFFBOARD fails over, s."""
TAKEOFF_SPEED = ParamDefault("MPC_TKO_SPEED", 1.5)
"""Takeoff climb speed, m/s."""
MIN_SETPOINT_RATE_HZ = 2.0
"""PX4 leaves OFFBOARD below this setpoint rate."""


def _mode_from_set_mode(custom_mode: int) -> str:
    name = modes.px4_mode_name(custom_mode)
    if name not in modes.PX4_MODES:
        raise ValueError(f"unknown PX4 custom_mode {custom_mode}")
    return name


def _mode_from_command(params: tuple[float, ...]) -> str:
    return modes.px4_mode_from_command(params[1], params[2])


_GLOBAL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})

# The commands MavlinkMissionManager::parse_mavlink_mission_item takes (others: MAV_MISSION_UNSUPPORTED).
# It takes them in every mission type: only fence and rally items in a mission are refused.
_ITEM_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_CONDITION_GATE,
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_WINCH, M.MAV_CMD_DO_GRIPPER, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME,
    M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_TRIGGER_CONTROL, M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_DO_MOUNT_CONFIGURE, M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    M.MAV_CMD_SET_CAMERA_FOCUS, M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_DO_CONTROL_VIDEO, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, M.MAV_CMD_OBLIQUE_SURVEY,
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, M.MAV_CMD_SET_CAMERA_MODE, M.MAV_CMD_SET_CAMERA_SOURCE,
    M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_CONDITION_DELAY,
    M.MAV_CMD_CONDITION_DISTANCE, M.MAV_CMD_DO_SET_ACTUATOR,
}) | FENCE_COMMANDS | RALLY_COMMANDS

PX4_MISSION = MissionFacts(
    # MAX_COUNT of mavlink_mission.h: CONFIG_NUM_MISSION_ITMES_SUPPORTED (10000 on px4_sitl), and
    # dataman's DM_KEY_FENCE_POINTS_MAX / DM_KEY_SAFE_POINTS_MAX; 64 fence items taken and 65
    # refused with NO_SPACE by PX4 SIH (main, 2026).
    max_items={MISSION: 10000, FENCE: 64, RALLY: 32},
    frames=frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                      M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_MISSION}),
    commands={MISSION: _ITEM_COMMANDS, FENCE: _ITEM_COMMANDS, RALLY: _ITEM_COMMANDS},
    refused_in_mission=FENCE_COMMANDS | RALLY_COMMANDS,
    upload_timeout_s=5.0,  # MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
    rerequest_interval_s=0.25,  # MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT; 0.26 s measured
    timeout_result=None,
    timeout_text="Operation timeout",
    timeout_severity=M.MAV_SEVERITY_CRITICAL,
    capacity_text=False,
    busy_result=M.MAV_MISSION_ERROR,
    wrong_item_result=None,
    bad_request_result=M.MAV_MISSION_ERROR,
    bad_request_ends_download=True,
    count_before_bad_request=False,
    clear_all_types_result=M.MAV_MISSION_ACCEPTED,
    home_is_item_zero=False,
    atomic_upload=True,
    requests_legacy=False,
    download_int_frames=True,
    legacy_warning=None,
    complete_text=None,
    mission_current_interval_s=1.0,  # _slow_rate_limiter
    fence_vertex_check_at_end=False,
    stateful_download=True,
    count_restarts_upload=False,
    unknown_type_result=M.MAV_MISSION_NO_SPACE,  # its MAX_COUNT of an unknown type is 0
    current_mission_mode=2,  # measured on PX4 SIH on the ground (MISSION_CURRENT {seq 0, total 65535, 1, 2})
)
"""PX4's mission manager (``src/modules/mavlink/mavlink_mission.cpp``)."""

PX4 = AutopilotFamily(
    name="px4",
    label="PX4",
    mav_autopilot=M.MAV_AUTOPILOT_PX4,
    boot_mode=LOITER_MODE,  # Commander starts in AUTO.LOITER (Hold), as PX4 SIH reports on the ground
    external_mode="OFFBOARD",
    land_mode="AUTO.LAND",
    rtl_mode="AUTO.RTL",
    mode_names=frozenset(modes.PX4_MODES),
    custom_mode=modes.px4_custom_mode,
    mode_name=modes.px4_mode_name,
    base_mode=modes.px4_base_mode,
    do_set_mode_params=modes.px4_do_set_mode_params,
    mode_from_set_mode=_mode_from_set_mode,
    mode_from_command=_mode_from_command,
    local_frames=frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED}),
    global_frames=_GLOBAL_FRAMES,
    # Measured on PX4 main (SIH): COMMAND_INT in MAV_FRAME_GLOBAL_INT only; MAV_FRAME_GLOBAL and
    # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT get UNSUPPORTED_MAV_FRAME for any command, DO_REPOSITION too
    # (so MAVSDK 4.1's goto_location, which sends MAV_FRAME_GLOBAL, is refused by the firmware).
    command_int_frames=frozenset({M.MAV_FRAME_GLOBAL_INT}),
    prearm_bit=False,
    refused_result=M.MAV_RESULT_TEMPORARILY_REJECTED,
    sysid_param="MAV_SYS_ID",
    tilt=ParamDefault("MPC_TILTMAX_AIR", 35.0),
    tilt_units_per_deg=1.0,
    setpoint_timeout=OFFBOARD_LOSS_TIMEOUT,
    home_is_local_origin=True,
    param_encoding=ParamEncoding.BYTEWISE,
    mission=PX4_MISSION,
    unknown_param_error=True,  # PARAM_ERROR DOES_NOT_EXIST for a read or set of a name it lacks (PX4 main)
    # MavlinkStreamADSBVehicle: each new transponder_report, with the flags it maps.
    adsb_forwarding=AdsbForwarding(streamed=False, kept_flags=(
        M.ADSB_FLAGS_VALID_COORDS | M.ADSB_FLAGS_VALID_ALTITUDE | M.ADSB_FLAGS_VALID_HEADING
        | M.ADSB_FLAGS_VALID_VELOCITY | M.ADSB_FLAGS_VALID_CALLSIGN | M.ADSB_FLAGS_VALID_SQUAWK)),
    # The firmware's bits less FTP, SET_ATTITUDE_TARGET and FLIGHT_TERMINATION, which the personality
    # does not do. Like the firmware it takes SET_POSITION_TARGET_GLOBAL_INT without the bit saying so.
    capabilities=(M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                  | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                  | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                  | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                  | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2),
    flight_sw_version=(1 << 24) | (15 << 16) | (0 << 8) | 255,  # 1.15.0, FIRMWARE_VERSION_TYPE_OFFICIAL
    default_intervals_s={
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_ATTITUDE: 0.1,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.05, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0, M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
        M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 10.0, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0, M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.2, M.MAVLINK_MSG_ID_VFR_HUD: 0.25,
    },
    # PX4's onboard/API link (mavlink_main.cpp, MAVLINK_MODE_ONBOARD), as measured on PX4 SIH; it
    # streams GPS_GLOBAL_ORIGIN on no link.
    firmware_intervals_s={
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 0.2, M.MAVLINK_MSG_ID_ATTITUDE: 0.01,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1 / 30, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.02,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.125, M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.2, M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.1,
        M.MAVLINK_MSG_ID_VFR_HUD: 0.1,
    },
)
