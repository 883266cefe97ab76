"""Formations over bad links and through lost vehicles: sitl-fleet and ``gcs run`` as subprocesses.

Issue #7: a lossy, late link (20 % loss, 100 ± 30 ms each way) still flies the swarm to its
settled shape without a pair closer than the safety distance; a killed member drops out of
the formation, which flies on; a killed leader hands the lead to the lowest healthy system
id, which then tracks the target; a vehicle whose radio comes back rejoins.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.scenarios.scenario import load_scenario
from benchmarks.common import reap

pytestmark = pytest.mark.slow  # loopback flights: tens of seconds each

SPEEDUP = "10"
GCS_TIMEOUT_S = 150.0
LOST_SPEEDUP = "5"
LOST_GCS_TIMEOUT_S = 300.0  # a hang guard: 540 s of flight at 5x is 108 s
OFFLINE_CLOSEST_PAIR_M = 19.70  # gcs simulate paper-three-continuous --duration 400
OFFLINE_SETTLED_S = 206.3
LOSS_PAIR_MARGIN_M = 0.5
LOSS_SETTLE_MARGIN_S = 10.0


def test_swarm_flies_through_loss_and_latency(sitl, gcs, tmp_path: Path, processes):
    scenario = load_scenario("paper-three-continuous")
    fleet = sitl("--scenario", scenario.name, "--speedup", SPEEDUP, "--loss", "20%", "--latency", "100",
                 "--jitter", "30", "--impair-seed", "7", count=3)
    flight = gcs("run", scenario.name, "--base-port", str(fleet.base_port), "--duration", "400", "--no-dashboard",
                 timeout_s=GCS_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    m = flight.metrics
    assert m["verdict"]["passed"], m["verdict"]
    # As on a clean link (offline: closest pair 19.70 m, settled at 206 s), within what the
    # loss can move: LOSS_PAIR_MARGIN_M and LOSS_SETTLE_MARGIN_S, the bounds the README quotes.
    assert m["min_pair_distance_m"] >= OFFLINE_CLOSEST_PAIR_M - LOSS_PAIR_MARGIN_M
    assert m["formation_settled_time_s"] is not None
    assert abs(m["formation_settled_time_s"] - OFFLINE_SETTLED_S) <= LOSS_SETTLE_MARGIN_S
    # No vehicle ever counted lost: 20-50 Hz telemetry outlives the loss.
    assert m["events"] == []
    reap(fleet.process)
    summary = (tmp_path / f"sitl-{fleet.base_port}.err").read_text()
    dropped = int(summary.split("impairment dropped ")[1].split(",")[0])
    sent = int(summary.split("sent ")[1].split(" ")[0].split(".")[0])
    assert dropped > 1000 and sent > 0


def test_lost_member_and_lost_leader(sitl, gcs):
    """paper-seven-continuous on ArduCopter: member 5 killed at formation t ≈ 140 s, the leader
    (system 1) at t ≈ 290 s; system 7 has a 3.5 s radio outage at t ≈ 200 s, long enough to be
    lost (3 s), short enough for its GCS failsafe (5 s since its last GCS heartbeat, which can
    be 1 s older than the outage), so it holds its position target in GUIDED and rejoins.
    ArduCopter, not PX4: PX4's 1 s offboard-loss failsafe is 0.1 s of wall time at --speedup 10,
    which a loaded machine can starve the ground station of; the lost-vehicle logic is the same
    for both families.

    On a busy machine (two CPU-bound processes beside the suite) the flight at 10x with the
    default 3 s failed: system 7 counts as lost for 0.5 s of sim time, 50 ms of wall time, which
    the ground station slept through (it read 7's packets from after the outage with the
    others' and never saw it lost); with 2 s it fell behind the seven vehicles instead and lost
    them all. At 5x, lost after 2 s, that window is 300 ms of wall time. (Lock-step would remove
    it, but on that machine the ArduCopter fleet stalled at every lock-step timeout, at 0.46x.)"""
    scenario = load_scenario("paper-seven-continuous")
    fleet = sitl("--scenario", scenario.name, "--speedup", LOST_SPEEDUP, "--autopilot", "ardupilot",
                 "--kill", "5@+150", "--kill", "1@+300", "--outage", "7@+210:213.5", count=7)
    flight = gcs("run", scenario.name, "--base-port", str(fleet.base_port), "--duration", "540", "--no-dashboard",
                 "--lost-after", "2", timeout_s=LOST_GCS_TIMEOUT_S)
    # It flew to the end, but without two of its vehicles: the exit status and the verdict say so.
    assert flight.returncode == 3, flight.stderr
    m = flight.metrics
    verdict = m["verdict"]
    assert {"flew_to_end", "none_lost", "none_released"} <= set(verdict["failed"]), verdict
    assert verdict["checks"]["safety_distance"]["passed"], verdict
    assert verdict["checks"]["none_lost"]["value"] == [0, 4, 6]
    assert verdict["checks"]["flew_to_end"]["value"]["inactive_at_end"] == [0, 4]
    events = [(e["event"], e["system_id"]) for e in m["events"]]
    assert ("lost", 5) in events and ("rejoined", 5) not in events
    assert ("lost", 7) in events and ("rejoined", 7) in events
    assert ("lost", 1) in events and ("leader", 2) in events
    times = {(e["event"], e["system_id"]): e["t_s"] for e in m["events"]}
    # The lead changes at the tick the leader is lost; system 7 rejoins 1.5 s (3.5 - 2) after it was lost.
    assert times[("leader", 2)] == times[("lost", 1)]
    assert times[("rejoined", 7)] - times[("lost", 7)] < 2.0
    assert m["leader_final"] == 1  # vehicle index 1 is system 2
    assert m["min_pair_distance_m"] >= scenario.safety_distance_m
    # The new leader tracks the target: within 5 m of it at the end (244 s after the failover).
    assert m["leader_target_distance_final_m"] < 5.0
    final = m["trajectory"][-1]
    assert final["active"] == [False, True, True, True, False, True, True]
    assert np.all(np.abs(np.array(final["pos_m"])[[1, 2, 3, 5, 6], 2] - scenario.z_d_m) < 0.5)
    assert "lost" in m["released"].get(f"udpout:127.0.0.1:{fleet.base_port} (system 1)", "")
