"""What an autopilot family is, as both the vehicle's personality and the ground station's
adapter rely on it: its MAV_AUTOPILOT value, the modes it flies the steps of a flight in,
its mode numbering, the frames it takes setpoints in, how it refuses a command, the
parameters (names and defaults) the other side counts on, how it carries integer
parameters and which streams it sends unasked.

One :class:`AutopilotFamily` per family: :data:`protocol.px4.PX4` and
:data:`protocol.ardupilot.ARDUCOPTER`.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from protocol.mission import MissionFacts
from protocol.param_protocol import ParamEncoding

FORCE_ARM_MAGIC = 21196
"""COMPONENT_ARM_DISARM param2 that forces arming or disarming, in both families."""
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME = 9
"""COMMAND_ACK result for a COMMAND_INT in a frame the vehicle does not take (MAVLink common,
newer than the dialect's MAV_RESULT)."""


@dataclass(frozen=True)
class ParamDefault:
    """A parameter one side sets and the other relies on: its name and its default (the family's units)."""

    name: str
    default: float


@dataclass(frozen=True, kw_only=True)
class StreamGroup:
    """An ArduPilot stream group: its REQUEST_DATA_STREAM id, its SRn_* rate parameter, its messages."""

    stream_id: int
    rate_param: str
    message_ids: tuple[int, ...]


@dataclass(frozen=True, kw_only=True)
class AdsbForwarding:
    """How an autopilot forwards the ADSB_VEHICLE reports its ADS-B receiver hears to its ground station.

    Attributes:
        streamed: it sends its list of aircraft as the ADSB_VEHICLE stream, one aircraft per message,
            each one's newest report as received, and only once a ground station asks for the stream
            (ArduPilot's AP_ADSB: ArduCopter SITL streams nothing unasked); False: it forwards every
            report as it arrives, unasked (PX4's ADSB_VEHICLE stream of ``transponder_report``).
        pass_interval_s: streamed: a new pass over the list starts at most this often (AP_ADSB: 1 s).
        keep_s: streamed: an aircraft not heard for this long leaves the list (VEHICLE_TIMEOUT_MS, 5 s).
        list_max: streamed: it keeps at most this many aircraft (ADSB_LIST_MAX, 25).
        kept_flags: the ADSB_FLAGS it passes on (PX4 maps six through its transponder_report and drops the
            rest, vertical velocity and simulated among them); None: the flags as received (ArduPilot).
    """

    streamed: bool
    pass_interval_s: float = 0.0
    keep_s: float = 0.0
    list_max: int = 0
    kept_flags: int | None = None


@dataclass(frozen=True, kw_only=True)
class AutopilotFamily:
    """One autopilot family's facts.

    Attributes:
        name: the command lines' name ("px4", "ardupilot").
        label: how logs and metrics name it ("PX4", "ArduPilot").
        mav_autopilot: its HEARTBEAT MAV_AUTOPILOT value.
        boot_mode, external_mode, land_mode, rtl_mode: mode names after boot, while flying a
            ground station's setpoints (OFFBOARD / GUIDED), landing and returning.
        mode_names: every mode name the family has.
        custom_mode: HEARTBEAT ``custom_mode`` of a mode name (ValueError if unknown).
        mode_name: name of a ``custom_mode`` (a descriptive name if unknown, never an error).
        base_mode: HEARTBEAT ``base_mode`` flags in a mode: ``base_mode(name, armed=...)``.
        do_set_mode_params: MAV_CMD_DO_SET_MODE params that select a mode.
        mode_from_set_mode: the mode a SET_MODE's ``custom_mode`` asks for; ValueError if none.
        mode_from_command: the mode MAV_CMD_DO_SET_MODE params (param1..param7) ask for; ValueError.
        local_frames: SET_POSITION_TARGET_LOCAL_NED frames it takes.
        global_frames: SET_POSITION_TARGET_GLOBAL_INT frames it takes.
        refused_result: the MAV_RESULT of a refused arm, disarm or takeoff.
        sysid_param: its own system id parameter.
        tilt: the tilt-limit parameter; ``tilt_units_per_deg`` its units (1: degrees, 100: cdeg).
        setpoint_timeout: how long it flies on without a setpoint (COM_OF_LOSS_T, GUID_TIMEOUT), s.
        home_is_local_origin: HOME_POSITION's x, y, z is home in the local frame, so home may
            stand in for GPS_GLOBAL_ORIGIN (PX4); else local NED is relative to the EKF origin.
        param_encoding: how PARAM_VALUE carries integers.
        capabilities: the AUTOPILOT_VERSION capability bits the simulated personality sends: the
            firmware's, less what the personality does not do (missions, FTP, ...).
        flight_sw_version: AUTOPILOT_VERSION.flight_sw_version of the firmware modelled here.
        default_intervals_s: message id -> interval the simulated personality streams unasked, s.
        firmware_intervals_s: the same at the firmware's own default rates, for the messages the
            personality builds (``sitl-fleet --firmware-streams``).
        stream_groups: REQUEST_DATA_STREAM groups (empty: the family ignores that message).
        prearm_bit: SYS_STATUS carries MAV_SYS_STATUS_PREARM_CHECK, healthy once it may arm in the
            current mode (ArduCopter); PX4 never sets it present or enabled.
        command_int_frames: the frames it takes a COMMAND_INT in, whatever the command (others get
            MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME); None: any frame.
        mission: how it answers the mission protocol (:mod:`protocol.mission`).
        unknown_param_error: it answers PARAM_REQUEST_READ or PARAM_SET of a parameter it lacks
            with PARAM_ERROR MAV_PARAM_ERROR_DOES_NOT_EXIST (PX4 main); else it says nothing.
        adsb_forwarding: how it passes on the ADS-B traffic its receiver hears.
    """

    name: str
    label: str
    mav_autopilot: int
    boot_mode: str
    external_mode: str
    land_mode: str
    rtl_mode: str
    mode_names: frozenset[str]
    custom_mode: Callable[[str], int]
    mode_name: Callable[[int], str]
    base_mode: Callable[..., int]
    do_set_mode_params: Callable[[str], tuple[float, ...]]
    mode_from_set_mode: Callable[[int], str]
    mode_from_command: Callable[[tuple[float, ...]], str]
    local_frames: frozenset[int]
    global_frames: frozenset[int]
    refused_result: int
    sysid_param: str
    tilt: ParamDefault
    tilt_units_per_deg: float
    setpoint_timeout: ParamDefault
    home_is_local_origin: bool
    param_encoding: ParamEncoding
    capabilities: int
    flight_sw_version: int
    default_intervals_s: Mapping[int, float]
    firmware_intervals_s: Mapping[int, float]
    stream_groups: tuple[StreamGroup, ...] = ()
    prearm_bit: bool
    command_int_frames: frozenset[int] | None = None
    mission: MissionFacts
    unknown_param_error: bool
    adsb_forwarding: AdsbForwarding

    def __repr__(self) -> str:
        return f"<AutopilotFamily {self.name}>"
