import pytest

from protocol.dialect import mavlink
from protocol.modes import (
    COPTER_MODES,
    PX4_MODES,
    copter_base_mode,
    copter_do_set_mode_params,
    copter_mode_name,
    copter_mode_number,
    px4_base_mode,
    px4_custom_mode,
    px4_do_set_mode_params,
    px4_mode_from_command,
    px4_mode_name,
)

CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
MANUAL = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
STABILIZE = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED


@pytest.mark.parametrize(
    ("name", "custom_mode"),
    [
        ("MANUAL", 65536),
        ("POSCTL", 196608),
        ("OFFBOARD", 393216),
        ("AUTO.TAKEOFF", 33816576),
        ("AUTO.LOITER", 50593792),
        ("AUTO.MISSION", 67371008),
        ("AUTO.RTL", 84148224),
        ("AUTO.LAND", 100925440),
        ("AUTO.PRECLAND", 151257088),
        ("POSCTL.ORBIT", 16973824),
    ],
)
def test_px4_custom_mode_known_values(name: str, custom_mode: int) -> None:
    assert px4_custom_mode(name) == custom_mode
    assert px4_mode_name(custom_mode) == name


def test_px4_layout_is_main_byte_2_sub_byte_3() -> None:
    assert px4_custom_mode("AUTO.LAND").to_bytes(4, "little") == bytes([0, 0, 4, 6])
    for name, (main, sub) in PX4_MODES.items():
        assert px4_custom_mode(name) == (main << 16) | (sub << 24)
        assert px4_mode_name(px4_custom_mode(name)) == name


def test_px4_names_are_case_insensitive() -> None:
    assert px4_custom_mode("auto.takeoff") == px4_custom_mode("AUTO.TAKEOFF")


def test_px4_unknown_values_get_readable_names() -> None:
    assert px4_mode_name(4 << 16) == "AUTO.SUB0"
    assert px4_mode_name((4 << 16) | (42 << 24)) == "AUTO.SUB42"
    assert px4_mode_name(99 << 16) == "PX4_UNKNOWN(main=99, sub=0)"
    assert px4_mode_name(0) == "PX4_UNKNOWN(main=0, sub=0)"
    assert px4_mode_name(px4_custom_mode("OFFBOARD") | 0xFFFF) == "OFFBOARD"  # reserved bits ignored


def test_px4_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError) as info:
        px4_custom_mode("GUIDED")
    message = str(info.value)
    assert "'GUIDED'" in message
    assert "OFFBOARD" in message and "AUTO.TAKEOFF" in message


def test_px4_do_set_mode_round_trip() -> None:
    param1, param2, param3 = px4_do_set_mode_params("AUTO.TAKEOFF")
    assert (param1, param2, param3) == (float(CUSTOM), 4.0, 2.0)
    assert px4_mode_from_command(param2, param3) == "AUTO.TAKEOFF"
    assert px4_mode_from_command(6.0, 0.0) == "OFFBOARD"
    with pytest.raises(ValueError, match="main mode 4 and sub mode 0"):
        px4_mode_from_command(4.0, 0.0)
    with pytest.raises(ValueError, match="whole number"):
        px4_mode_from_command(3.5, 0.0)


def test_px4_base_mode_flags() -> None:
    assert px4_base_mode("OFFBOARD", armed=True) == CUSTOM | AUTO | GUIDED | STABILIZE | ARMED == 157
    assert px4_base_mode("AUTO.LAND", armed=False) == CUSTOM | AUTO | GUIDED | STABILIZE
    assert px4_base_mode("POSCTL", armed=False) == CUSTOM | MANUAL | STABILIZE | GUIDED
    assert px4_base_mode("ALTCTL", armed=True) == CUSTOM | MANUAL | STABILIZE | ARMED
    assert px4_base_mode("MANUAL", armed=False) == CUSTOM | MANUAL | STABILIZE
    assert px4_base_mode("MANUAL", armed=False, rotary_wing=False) == CUSTOM | MANUAL
    assert px4_base_mode("ACRO", armed=False) == CUSTOM | MANUAL


@pytest.mark.parametrize(
    ("name", "number"),
    [
        ("STABILIZE", 0), ("ACRO", 1), ("ALT_HOLD", 2), ("AUTO", 3), ("GUIDED", 4), ("LOITER", 5),
        ("RTL", 6), ("CIRCLE", 7), ("LAND", 9), ("DRIFT", 11), ("SPORT", 13), ("FLIP", 14),
        ("AUTOTUNE", 15), ("POSHOLD", 16), ("BRAKE", 17), ("THROW", 18), ("AVOID_ADSB", 19),
        ("GUIDED_NOGPS", 20), ("SMART_RTL", 21),
    ],
)  # fmt: skip
def test_copter_mode_numbers(name: str, number: int) -> None:
    assert copter_mode_number(name) == number
    assert copter_mode_name(number) == name


def test_copter_table_is_a_bijection_and_unknowns_are_handled() -> None:
    assert len(set(COPTER_MODES.values())) == len(COPTER_MODES)
    assert "ENUM_END" not in COPTER_MODES
    assert copter_mode_name(99) == "COPTER_MODE_99"
    with pytest.raises(ValueError) as info:
        copter_mode_number("OFFBOARD")
    assert "'OFFBOARD'" in str(info.value) and "GUIDED" in str(info.value)


def test_copter_do_set_mode_and_base_mode() -> None:
    assert copter_do_set_mode_params("guided") == (float(CUSTOM), 4.0)
    assert copter_base_mode("GUIDED", armed=True) == CUSTOM | STABILIZE | MANUAL | GUIDED | ARMED == 217
    assert copter_base_mode("STABILIZE", armed=False) == CUSTOM | STABILIZE | MANUAL == 81
    assert copter_base_mode("LAND", armed=True) & GUIDED == 0
    with pytest.raises(ValueError):
        copter_base_mode("POSCTL", armed=False)
