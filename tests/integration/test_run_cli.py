"""``gcs run`` and ``gcs demo`` command lines: bad input is one line and exit code 2, before any network."""
from __future__ import annotations

import pytest

from gcs.cli.main import main
from gcs.flight.demo import demo_speedup
from gcs.scenarios.scenario import load_scenario


@pytest.mark.parametrize("argv, message", [
    (["run", "paper-nine"], "unknown scenario"),
    (["run", "paper-three-continuous", "--connect", *(f"udpout:127.0.0.1:{14540 + i}" for i in range(4))],
     "has 3 vehicles but --connect gave 4"),
    (["run", "paper-three-continuous", "--vehicles", "1,2,1"], "a vehicle is named twice"),
    (["run", "paper-three-continuous", "--vehicles", "1,2"], "has 3 vehicles but --vehicles names 2"),
    (["run", "paper-three-continuous", "--vehicles", "east:1,east:2,east:3"], "NAME:SYSID needs --network"),
    (["run", "paper-three-continuous", "--network", "udpout:127.0.0.1:14540"], "expected NAME=URL"),
    (["run", "paper-three-continuous", "--network", "a=udpout:127.0.0.1:14540", "--network", "a=udpin:0.0.0.0:1"],
     "a network is named twice"),
    (["run", "paper-case1", "--connect", "serial:/dev/ttyUSB0"], "unknown scheme"),
    (["run", "paper-case1", "--rate-hz", "0"], "must be a positive number"),
    (["run", "paper-case1", "--base-port", "70000"], "port must be within"),
    (["run", "paper-seven", "--sysid-base", "250"], "exceed 254"),
    (["demo", "--scenario", "paper-nine"], "unknown scenario"),
    (["demo", "--speedup", "-3"], "must be a positive number"),
    (["demo", "--sitl-args=--base-port=9"], "is set by gcs demo itself"),
    (["demo", "--sitl-args", "--loss 'unclosed"], "cannot split"),
    (["run", "paper-case1", "--lost-after", "0"], "must be a positive number"),
    (["run", "paper-case1", "--command-retries", "-1"], "whole number"),
    (["run", "paper-case1", "--signing-key", "ab" * 31], "a hex signing key has 64 digits, this one has 62"),
    (["run", "paper-case1", "--signing-key", "/no/such/key"], "no such key file"),
    (["demo", "--signing-key", ""], "empty signing key"),
    (["run", "paper-case1", "--target-source", "adsb:5"], "expected follow-target"),
    (["run", "paper-case1", "--target-source", "global-position"], "expected follow-target"),
    (["run", "paper-case1", "--target-source", "follow-target:300"], "must be 1..255"),
    (["run", "paper-case1", "--track-link", "serial:/dev/ttyUSB0"], "unknown scheme"),
])
def test_bad_input_exits_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as info:
        raise SystemExit(main(argv))
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.strip().splitlines()) == 1
    assert message in captured.err
    assert "ab" * 31 not in captured.err  # a signing key is never echoed


def test_demo_flies_a_scenario_in_about_a_minute():
    assert demo_speedup(load_scenario("paper-three-continuous")) == pytest.approx(1000.0 / 60.0)
    assert demo_speedup(load_scenario("paper-case1"), duration_s=30.0) == 1.0


def test_target_source_makes_any_scenario_follow_a_live_target():
    from gcs.flight.run import with_live_target
    scenario = with_live_target(load_scenario("paper-three-continuous"), "global-position:42")
    assert (scenario.live_target.source, scenario.live_target.system_id) == ("global-position", 42)
    assert scenario.live_target.lost_after_s == 3.0
    silent = with_live_target(load_scenario("live-target-silent"), "follow-target")
    assert silent.live_target.system_id is None and silent.live_target.silences_s  # the scenario's own settings kept
