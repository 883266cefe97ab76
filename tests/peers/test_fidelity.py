"""The cheap part of the fidelity probe against real firmware: the facts ../shared/peers/README.md states.

Streams before and after a ground station's requests and a few parameters, on ArduCopter and on
PX4 (plus PX4's NAV_TAKEOFF below home), each beside our personality. The firmware is held to the
README, and the personality (as the probe runs it, ``--boot firmware --firmware-streams``) to the
firmware on these facts; docs/autopilot-fidelity.md has the rest, each difference explained.
"""
from __future__ import annotations

import pytest

from benchmarks.autopilot_fidelity import (QUICK_PARAMETERS, STREAM_WINDOW_S, TAKEOFF_BELOW_HOME, Findings,
                                           probe_family_pair)
from benchmarks.peers import PeerNotFound, find_launcher


def _probe(family: str) -> tuple[Findings, Findings]:
    try:
        find_launcher("arducopter" if family == "ardupilot" else "px4")
    except PeerNotFound as exc:
        pytest.skip(str(exc))
    (result,) = probe_family_pair([family], quick=True)
    return result.firmware, result.personality


def _streamed(rates: dict[str, float]) -> set[str]:
    """Messages that came at least twice in the window: streams, not one-off replies."""
    return {name for name, hz in rates.items() if hz * STREAM_WINDOW_S >= 2}


def test_arducopter_streams_only_when_asked_and_names_its_ids_the_4_7_way() -> None:
    firmware, personality = _probe("ardupilot")
    assert firmware.values[("a", "HEARTBEAT autopilot")] == "ARDUPILOTMEGA"
    # Nothing but HEARTBEAT until asked. Not streams: its boot STATUSTEXTs, and the PARAM_VALUEs
    # it sends when it sets a parameter itself while booting.
    assert _streamed(firmware.streams["by default"]) - {"HEARTBEAT", "STATUSTEXT", "PARAM_VALUE"} == set()
    for name in ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"):
        assert firmware.values[("a", f"SET_MESSAGE_INTERVAL {name} " +
                                {"LOCAL_POSITION_NED": "20", "ATTITUDE": "10", "GLOBAL_POSITION_INT": "5",
                                 "SYS_STATUS": "1"}[name] + " Hz")] == "ACCEPTED"
    after = firmware.streams["after the requests"]
    assert 8.0 <= after["ATTITUDE"] <= 12.0
    assert 4.0 <= after["GLOBAL_POSITION_INT"] <= 6.0
    assert "LOCAL_POSITION_NED" not in after  # only once the EKF has an origin, ~20 s after boot
    assert firmware.values[("b", "MAV_SYSID")] == "1 (INT16)"
    assert firmware.values[("b", "MAV_GCS_SYSID")] == "255 (INT16)"
    assert firmware.values[("b", "SYSID_THISMAV")] == "absent"
    assert firmware.values[("b", "SYSID_MYGCS")] == "absent"
    assert firmware.values[("b", "FENCE_ENABLE")] == "0 (INT8)"
    assert personality.values[("a", "HEARTBEAT autopilot")] == "ARDUPILOTMEGA"
    for name in QUICK_PARAMETERS["ardupilot"]:  # 4.7's names, types and defaults
        assert personality.values[("b", name)] == firmware.values[("b", name)], name
    assert _streamed(personality.streams["by default"]) - {"HEARTBEAT", "STATUSTEXT"} == set()
    assert "LOCAL_POSITION_NED" not in personality.streams["after the requests"]  # no EKF origin yet


def test_px4_streams_unasked_and_takes_off_below_home() -> None:
    firmware, personality = _probe("px4")
    assert firmware.values[("a", "HEARTBEAT autopilot")] == "PX4"
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"} \
        <= _streamed(firmware.streams["by default"])
    after = firmware.streams["after the requests"]
    assert 16.0 <= after["LOCAL_POSITION_NED"] <= 24.0
    assert 8.0 <= after["ATTITUDE"] <= 12.0
    assert firmware.values[("b", "MIS_TAKEOFF_ALT")] == "2.5 (REAL32)"
    # Raised to home + MIS_TAKEOFF_ALT, not refused (issue 14; the personality says DENIED).
    assert firmware.values[("c", TAKEOFF_BELOW_HOME)] == "ACCEPTED"
    assert personality.values[("a", "HEARTBEAT autopilot")] == "PX4"
    assert personality.values[("c", TAKEOFF_BELOW_HOME)] == "ACCEPTED"
    for name in QUICK_PARAMETERS["px4"]:
        assert personality.values[("b", name)] == firmware.values[("b", name)], name
