"""Separate simulations keep their own clocks: two ``sitl-fleet`` processes, one formation.

Vehicles 1-2 are served by one process, vehicle 3 by another (``--shard``): started seconds
apart, their clocks start apart; at different speed-ups they also run apart. The ground station
must fly the first (no vehicle lost while its packets keep coming) and refuse the second with a
clear message instead of flying a broken formation.
"""
from __future__ import annotations

import time

from tests.fleet_process import GCS_RUN_TIMEOUT_S

SCENARIO = "paper-three-continuous"


def _two_fleets(sitl, *, speedups: tuple[str, str], apart_s: float = 0.0):
    first = sitl("--scenario", SCENARIO, "--shard", "0/2", "--speedup", speedups[0], count=2)
    time.sleep(apart_s)
    second = sitl("--scenario", SCENARIO, "--shard", "1/2", "--sysid-base", "3", "--speedup", speedups[1], count=1)
    return [f"udpout:127.0.0.1:{first.base_port}", f"udpout:127.0.0.1:{first.base_port + 1}",
            f"udpout:127.0.0.1:{second.base_port}"]


def test_two_fleets_booted_apart_at_one_speed_fly_one_formation(sitl, gcs):
    urls = _two_fleets(sitl, speedups=("2", "2"), apart_s=3.0)  # light enough to hold its rate on a busy machine
    flight = gcs("run", SCENARIO, "--duration", "40", "--no-dashboard", "--connect", *urls,
                 timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    metrics = flight.metrics
    assert metrics["events"] == [] and metrics["released"] == {}
    assert metrics["clock_rate_spread"] < 0.03
    assert metrics["min_pair_distance_m"] >= metrics["safety_distance_m"]


def test_two_fleets_at_different_speedups_stop_with_a_clear_message(sitl, gcs):
    urls = _two_fleets(sitl, speedups=("6", "4"))
    flight = gcs("run", SCENARIO, "--duration", "120", "--no-dashboard", "--connect", *urls,
                 timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 1
    last = flight.stderr.strip().splitlines()[-1]
    assert "the vehicles' clocks run at different rates" in last and "system 3's clock ran at 0.6" in last, last
    assert "stopping" in last
    assert "lost" not in flight.stderr
    kinds = [event["event"] for event in flight.metrics["events"]]
    assert kinds == ["clock rates differ"]
    assert flight.metrics["sim_time_s"] < 40.0  # judged over the first 30 s of formation, then landed
