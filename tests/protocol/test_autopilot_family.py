"""The family facts are consistent with the mode tables they name."""
from __future__ import annotations

import pytest

from protocol.ardupilot import ARDUCOPTER
from protocol.autopilot_family import AutopilotFamily
from protocol.dialect import mavlink as M
from protocol.px4 import PX4, LOITER_MODE, TAKEOFF_MODE


@pytest.mark.parametrize("facts", [PX4, ARDUCOPTER], ids=repr)
def test_every_named_mode_exists_and_round_trips(facts: AutopilotFamily) -> None:
    for mode in (facts.boot_mode, facts.external_mode, facts.land_mode, facts.rtl_mode):
        assert mode in facts.mode_names
        assert facts.mode_from_set_mode(facts.custom_mode(mode)) == mode
        params = facts.do_set_mode_params(mode)
        assert facts.mode_from_command(params + (0.0,) * (7 - len(params))) == mode


def test_px4_sub_modes_are_px4_modes() -> None:
    assert {TAKEOFF_MODE, LOITER_MODE} <= PX4.mode_names


@pytest.mark.parametrize("facts", [PX4, ARDUCOPTER], ids=repr)
def test_an_unknown_custom_mode_is_refused(facts: AutopilotFamily) -> None:
    with pytest.raises(ValueError, match=facts.label.replace("ArduPilot", "ArduCopter")):
        facts.mode_from_set_mode(0xFFFF_FFFF)


def test_both_take_the_ground_stations_setpoint_frame_and_only_arducopter_groups_streams() -> None:
    assert M.MAV_FRAME_LOCAL_NED in PX4.local_frames & ARDUCOPTER.local_frames
    assert PX4.stream_groups == () and {g.rate_param for g in ARDUCOPTER.stream_groups} == {
        "SR0_EXT_STAT", "SR0_POSITION", "SR0_EXTRA1", "SR0_EXTRA3"}
