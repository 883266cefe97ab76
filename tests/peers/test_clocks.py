"""Real PX4 SIH at ``--speed 5``: three instances need more than this machine's two cores, so each
runs slower than asked and at its own rate (../shared/peers/README.md), and the ground station
gets too little CPU to keep their 1 s offboard-loss timeout at times. It must either fly a
formation that keeps the scenario's distances (its verdict may still fail, on lag, said in one
line), or stop with one clear line (in the formation:
naming the clocks that run apart) and land the rest; never hang, never fly a broken formation,
and never call a vehicle lost while its packets keep coming. Here it mostly stops during the
take-off, a vehicle having left OFFBOARD after seconds without a setpoint."""
from __future__ import annotations

import pytest

from benchmarks.peer_formation import FleetMix, FlightPlan, fly, kept_properties
from benchmarks.peers import PeerNotFound, find_launcher
from gcs.scenarios.scenario import load_scenario

SCENARIO = load_scenario("paper-three-continuous")


def test_px4_sped_up_past_the_machine_flies_safely_or_stops_naming_the_clocks(tmp_path) -> None:
    try:
        find_launcher("px4")
    except PeerNotFound as exc:
        pytest.skip(str(exc))
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(px4=3), duration_s=120.0, speedup=5.0)
    run = fly(plan, work_dir=tmp_path)  # bounded in wall time: it must not hang
    lines = run.stderr.strip().splitlines()
    if run.returncode in (0, 3):
        # Flown to the end. A vehicle starved past its timeout may fail over and be released (said,
        # and left to its autopilot), and the ground station may fall behind: then the verdict fails
        # and says so in one line (exit 3); the formation of the rest must keep its distances.
        kept = [c for c in kept_properties(SCENARIO, run).checks if c.name in ("safety", "clearance")]
        assert kept and all(c.passed for c in kept), [c.detail for c in kept]
        if run.returncode == 3:
            assert lines and lines[-1].startswith("gcs run: error: the flight broke "), run.stderr
            assert not {"safety_distance", "obstacle_clearance"} & set(run.metrics["verdict"]["failed"])
    else:
        # Stopped: one line that says why (a clock named, or the vehicle that could not keep up at start-up).
        assert run.returncode == 1 and lines and lines[-1].startswith("gcs run: error: "), run.stderr
    if run.metrics is not None:
        events = [event["event"] for event in run.metrics["events"]]
        assert "lost" not in events, run.stderr
        if run.returncode == 1:
            assert events and events[-1] == "clock rates differ", run.stderr
