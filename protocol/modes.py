"""Flight modes of PX4 and ArduCopter as they appear in HEARTBEAT and MAV_CMD_DO_SET_MODE.

PX4 (``src/modules/commander/px4_custom_mode.h``) packs its mode into ``custom_mode`` as a
little-endian union ``{uint16 reserved; uint8 main_mode; uint8 sub_mode}``, i.e.
``custom_mode = (main_mode << 16) | (sub_mode << 24)``. Names follow QGroundControl and
MAVSDK: the main mode, plus ``.SUB`` for AUTO and POSCTL sub modes ("AUTO.TAKEOFF").
DO_SET_MODE on PX4: param1 = base_mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
param2 = main mode, param3 = sub mode.

ArduCopter puts its mode number (the dialect's COPTER_MODE enum) in ``custom_mode``, and
takes it in DO_SET_MODE param2 (param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED).

The base_mode helpers reproduce what each autopilot puts in HEARTBEAT.base_mode: PX4's
``get_mavlink_navigation_mode()`` (mavlink_messages.cpp) and ArduCopter's
``GCS_MAVLINK_Copter::base_mode()``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

from protocol.dialect import mavlink

_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_MANUAL = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
_STABILIZE = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
_GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
_AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED

PX4_MAIN_MODES: dict[str, int] = {
    "MANUAL": 1,
    "ALTCTL": 2,
    "POSCTL": 3,
    "AUTO": 4,
    "ACRO": 5,
    "OFFBOARD": 6,
    "STABILIZED": 7,
    "RATTITUDE": 8,
}
PX4_AUTO_SUB_MODES: dict[str, int] = {
    "READY": 1,
    "TAKEOFF": 2,
    "LOITER": 3,
    "MISSION": 4,
    "RTL": 5,
    "LAND": 6,
    "RTGS": 7,  # removed from PX4 in 2020; kept to name old firmware's heartbeats
    "FOLLOW_TARGET": 8,
    "PRECLAND": 9,
    "VTOL_TAKEOFF": 10,
}
PX4_POSCTL_SUB_MODES: dict[str, int] = {"ORBIT": 1}

PX4_MODES: dict[str, tuple[int, int]] = {
    **{name: (main, 0) for name, main in PX4_MAIN_MODES.items() if name != "AUTO"},
    **{f"AUTO.{name}": (PX4_MAIN_MODES["AUTO"], sub) for name, sub in PX4_AUTO_SUB_MODES.items()},
    **{f"POSCTL.{name}": (PX4_MAIN_MODES["POSCTL"], sub) for name, sub in PX4_POSCTL_SUB_MODES.items()},
}
"""PX4 mode name -> (main mode, sub mode)."""

_PX4_NAMES: dict[tuple[int, int], str] = {pair: name for name, pair in PX4_MODES.items()}
_PX4_MAIN_NAMES: dict[int, str] = {main: name for name, main in PX4_MAIN_MODES.items()}

COPTER_MODES: dict[str, int] = {
    entry.name.removeprefix("COPTER_MODE_"): number
    for number, entry in mavlink.enums["COPTER_MODE"].items()
    if not entry.name.endswith("_ENUM_END")
}
"""ArduCopter mode name -> mode number, from the dialect's COPTER_MODE enum."""

_COPTER_NAMES: dict[int, str] = {number: name for name, number in COPTER_MODES.items()}

# ArduCopter sets GUIDED_ENABLED in these modes (the ones driven by its position controller).
_COPTER_POSITION_MODES = frozenset(
    {"AUTO", "RTL", "LOITER", "AVOID_ADSB", "FOLLOW", "GUIDED", "CIRCLE", "POSHOLD", "BRAKE", "SMART_RTL"}
)


def _unknown(family: str, name: str, valid: Mapping[str, object]) -> ValueError:
    return ValueError(f"unknown {family} mode {name!r}; valid modes: {', '.join(valid)}")


def _px4_pair(name: str) -> tuple[int, int]:
    pair = PX4_MODES.get(name.strip().upper())
    if pair is None:
        raise _unknown("PX4", name, PX4_MODES)
    return pair


def px4_custom_mode(name: str) -> int:
    """HEARTBEAT/SET_MODE ``custom_mode`` of a PX4 mode name ("POSCTL", "AUTO.LAND", ...)."""
    main, sub = _px4_pair(name)
    return (main << 16) | (sub << 24)


def px4_mode_name(custom_mode: int) -> str:
    """Name of a PX4 ``custom_mode``; unknown values get a descriptive name, never an error."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = _PX4_NAMES.get((main, sub))
    if name is not None:
        return name
    main_name = _PX4_MAIN_NAMES.get(main)
    if main_name is None:
        return f"PX4_UNKNOWN(main={main}, sub={sub})"
    return f"{main_name}.SUB{sub}"


def px4_do_set_mode_params(name: str) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE (param1, param2, param3) that puts PX4 into ``name``."""
    main, sub = _px4_pair(name)
    return float(_CUSTOM), float(main), float(sub)


def _integral(value: float, what: str) -> int:
    if not math.isfinite(value):  # int() raises OverflowError on infinity, not ValueError
        raise ValueError(f"{what} must be a whole number, got {value!r}")
    number = int(value)
    if number != value:
        raise ValueError(f"{what} must be a whole number, got {value!r}")
    return number


def px4_mode_from_command(param2: float, param3: float) -> str:
    """PX4 mode name requested by DO_SET_MODE (param2 = main mode, param3 = sub mode).

    Raises ValueError for a combination PX4 does not have.
    """
    main = _integral(param2, "DO_SET_MODE param2 (PX4 main mode)")
    sub = _integral(param3, "DO_SET_MODE param3 (PX4 sub mode)")
    name = _PX4_NAMES.get((main, sub))
    if name is None:
        raise ValueError(f"no PX4 mode has main mode {main} and sub mode {sub}; valid modes: {', '.join(PX4_MODES)}")
    return name


def px4_base_mode(name: str, *, armed: bool, rotary_wing: bool = True) -> int:
    """HEARTBEAT ``base_mode`` PX4 sends in mode ``name``."""
    main, _ = _px4_pair(name)
    flags = _CUSTOM | (_ARMED if armed else 0)
    main_name = _PX4_MAIN_NAMES[main]
    if main_name in ("AUTO", "OFFBOARD"):
        return flags | _AUTO | _STABILIZE | _GUIDED
    if main_name == "POSCTL":
        return flags | _MANUAL | _STABILIZE | _GUIDED
    if main_name in ("ALTCTL", "STABILIZED"):
        return flags | _MANUAL | _STABILIZE
    if main_name == "MANUAL":
        return flags | _MANUAL | (_STABILIZE if rotary_wing else 0)
    return flags | _MANUAL  # ACRO, RATTITUDE


def copter_mode_number(name: str) -> int:
    """ArduCopter mode number of ``name`` ("GUIDED" -> 4); ValueError if unknown."""
    number = COPTER_MODES.get(name.strip().upper())
    if number is None:
        raise _unknown("ArduCopter", name, COPTER_MODES)
    return number


def copter_mode_name(number: int) -> str:
    """ArduCopter mode name of ``number``; unknown numbers give "COPTER_MODE_<n>"."""
    return _COPTER_NAMES.get(number, f"COPTER_MODE_{number}")


def copter_do_set_mode_params(name: str) -> tuple[float, float]:
    """MAV_CMD_DO_SET_MODE (param1, param2) that puts ArduCopter into ``name``."""
    return float(_CUSTOM), float(copter_mode_number(name))


def copter_base_mode(name: str, *, armed: bool) -> int:
    """HEARTBEAT ``base_mode`` ArduCopter sends in mode ``name``."""
    key = name.strip().upper()
    copter_mode_number(key)  # validates the name
    flags = _CUSTOM | _STABILIZE | _MANUAL | (_ARMED if armed else 0)
    if key in _COPTER_POSITION_MODES:
        flags |= _GUIDED
    return flags
