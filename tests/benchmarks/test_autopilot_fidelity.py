"""The fidelity report's judgement without a probe: what counts as the same, what is explained."""
from __future__ import annotations

from benchmarks.autopilot_fidelity import (ARM_ATTEMPTS, EXPLAINED, FAMILIES, PARAMETERS, FamilyResult, Findings,
                                           _same_value, render)
from protocol.dialect import mavlink as M


def test_times_heights_and_attempts_compare_with_their_tolerances_and_the_words_around_them():
    assert _same_value("d", "boot to first accepted arm, s", "43.4", "42.0")
    assert _same_value("d", "boot to first accepted arm, s", "≤ 15.7 (first attempt)", "≤ 16.2 (first attempt)")
    assert not _same_value("d", "boot to first accepted arm, s", "15.7", "≤ 16.2 (first attempt)")
    assert not _same_value("d", "takeoff: time to 4.5 m above home, s", "7.4", "2.0")
    assert _same_value("d", "height above home 5 s after the takeoff below home, m", "-0.3", "0.0")
    assert not _same_value("d", "height above home once the takeoff is done, m", "4.7", "2.5")
    assert _same_value("d", ARM_ATTEMPTS, "4", "3") and not _same_value("d", ARM_ATTEMPTS, "4", "1")
    assert not _same_value("c", "in the air: NAV_TAKEOFF again", "ACCEPTED", "TEMPORARILY_REJECTED")


def test_an_explained_difference_is_marked_and_gives_its_reason_an_unexplained_one_is_listed():
    firmware, personality = Findings(), Findings()
    for f, value in ((firmware, "0 (INT8)"), (personality, "5 (INT8)")):
        f.put("b", "FS_GCS_ENABLE", value)
    firmware.put("b", "FENCE_ENABLE", "0 (INT8)")
    personality.put("b", "FENCE_ENABLE", "1 (INT8)")
    text = render([FamilyResult(family="ardupilot", firmware=firmware, personality=personality, firmware_url="tcp:x",
                                wall_s=1.0)], "python -m benchmarks.autopilot_fidelity")
    assert "| FS_GCS_ENABLE | 0 (INT8) | 5 (INT8) | explained |" in text
    assert "| FENCE_ENABLE | 0 (INT8) | 1 (INT8) | **different** |" in text
    assert "2 differences: 1 explained" in text
    assert EXPLAINED[("ardupilot", "FS_GCS_ENABLE")] in text


def test_every_explanation_names_a_family_and_a_message_or_parameter_it_can_meet():
    for family, item in EXPLAINED:
        assert family in FAMILIES
        if item.startswith("stream "):
            assert hasattr(M, f"MAVLINK_MSG_ID_{item.removeprefix('stream ')}"), item
        elif item.isupper():
            assert item in PARAMETERS[family], item
