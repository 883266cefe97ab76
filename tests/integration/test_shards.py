"""One formation over two ``sitl-fleet --shard`` processes on loopback (issue 16 item 5).

``benchmarks.netns_shards`` flies shards on separate network namespaces (root only); here the
same split runs in any pytest: shard 0/2 serves vehicles 1-2 of paper-three-continuous on one
``--base-port``, shard 1/2 vehicle 3 on another, and one ``gcs run --connect`` flies all three.
Both shards are paced at 2x, which each holds on a busy machine. Not lock-step: each lock-step
fleet waits only for its own vehicles' setpoints, so two of them drift apart (measured: system
1's clock at 0.903 s per second against system 3's 1.000) and the ground station rightly stops
the run (tests/integration/test_independent_clocks.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from gcs.scenarios.scenario import load_scenario
from tests.fleet_process import GCS_RUN_TIMEOUT_S

SCENARIO = "paper-three-continuous"
DURATION_S = 40.0
RATE_HZ = 20
PACE = ("--speedup", "2")
Z_TOLERANCE_M = 0.5  # the altitude hold of a settled vehicle, as tests/integration/test_reliability.py


def test_two_shards_on_loopback_fly_one_formation(sitl, gcs):
    scenario = load_scenario(SCENARIO)
    first = sitl("--scenario", SCENARIO, "--shard", "0/2", *PACE, count=2)
    second = sitl("--scenario", SCENARIO, "--shard", "1/2", "--sysid-base", "3", *PACE, count=1)
    assert first.base_port != second.base_port
    urls = [f"udpout:127.0.0.1:{first.base_port}", f"udpout:127.0.0.1:{first.base_port + 1}",
            f"udpout:127.0.0.1:{second.base_port}"]
    flight = gcs("run", SCENARIO, "--duration", f"{DURATION_S:g}", "--no-dashboard", "--connect", *urls,
                 timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    m = flight.metrics
    assert "3 vehicle(s) over MAVLink" in flight.stdout
    assert m["sim_time_s"] == pytest.approx(DURATION_S)
    assert m["setpoints_sent"] == 3 * round(DURATION_S * RATE_HZ)  # every vehicle, every tick
    assert m["events"] == [] and m["released"] == {}  # none lost, none released
    assert m["min_pair_distance_m"] >= scenario.safety_distance_m
    assert m["min_obstacle_distance_m"] >= scenario.min_obstacle_clearance_m
    final = m["trajectory"][-1]
    assert final["active"] == [True, True, True]  # every vehicle flew to the end, in the formation
    assert np.all(np.abs(np.array(final["pos_m"])[:, 2] - scenario.z_d_m) < Z_TOLERANCE_M)
