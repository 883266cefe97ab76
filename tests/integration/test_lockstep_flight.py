"""Lock-step over loopback: ``sitl-fleet --lockstep`` and ``gcs run`` fly the paced flight
(how much faster: ``python -m benchmarks.speedup``).

The reference is the same scenario with the fleet paced at 10 times real time (what the
speed-up benchmark calls its reference); the lock-step flight must keep to it within the
tolerance of the offline-vs-MAVLink agreement (tests/integration/test_mavlink_flight.py).
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from tests.fleet_process import GCS_RUN_TIMEOUT_S
from tests.integration.conftest import start_sitl, run_gcs

pytestmark = pytest.mark.slow  # two loopback flights

SCENARIO = "paper-three-continuous"
DURATION_S = 120.0
# Lock-step repeats the paced flight: every lead ended within 0.007 m of it and its closest pair
# within 0.0003 m (2026-12-23, load 5 on two cores); the bounds leave room for a paced
# reference that a loaded machine delays, and the README quotes them.
END_GAP_M = 0.25
METRIC_GAP_M = 0.1
STREAMS = ("--stream", "HEARTBEAT=1", "--stream", "SYS_STATUS=1", "--stream", "ATTITUDE=5",
           "--stream", "LOCAL_POSITION_NED=20")


def _fly(processes, tmp_path, *fleet_args: str, gcs_args: tuple[str, ...] = ()) -> tuple[dict, str]:
    sitl = start_sitl(processes, tmp_path, "--scenario", SCENARIO, *STREAMS, *fleet_args, count=3)
    flight = run_gcs(processes, tmp_path, "run", SCENARIO, "--base-port", str(sitl.base_port), "--duration",
                     f"{DURATION_S:g}", "--no-dashboard", *gcs_args, timeout_s=GCS_RUN_TIMEOUT_S,
                     metrics_name=f"metrics-{sitl.base_port}.json")
    assert flight.returncode == 0, flight.stderr
    sitl.process.terminate()
    sitl.process.wait(30)
    summary = (tmp_path / f"sitl-{sitl.base_port}.err").read_text()
    assert flight.metrics is not None
    return flight.metrics, summary


def test_lockstep_flight_matches_the_paced_one(processes, tmp_path):
    """The default lead (one tick), the 50 ms lead, and the default lead with both processes polling
    their sockets (``--busy-poll``), as the speed-up benchmark's fastest runs do."""
    paced, _ = _fly(processes, tmp_path, "--speedup", "10")
    for lead, poll in (("0.025", ()), ("0.05", ()), ("0.025", ("--busy-poll",))):
        locked, summary = _fly(processes, tmp_path, "--lockstep", "--lockstep-lead", lead, *poll, gcs_args=poll)
        # It ran in lock-step. How fast is python -m benchmarks.speedup's figure, not this test's: on a
        # busy machine (two CPU-bound processes beside the suite) it ran at 8.78x, slower than the reference.
        assert re.search(r"lock-step at [\d.]+x", summary), summary
        assert locked["sim_time_s"] == pytest.approx(DURATION_S)
        assert locked["setpoints_sent"] == paced["setpoints_sent"] == 3 * round(DURATION_S * 20)
        gap_m = np.linalg.norm(np.array(locked["trajectory"][-1]["pos_m"])
                               - np.array(paced["trajectory"][-1]["pos_m"]), axis=1)
        assert gap_m.max() < END_GAP_M, (lead, poll, gap_m)
        for key in ("min_pair_distance_m", "min_obstacle_distance_m"):
            assert locked[key] == pytest.approx(paced[key], abs=METRIC_GAP_M), (lead, poll, key)
        assert not locked["released"]  # no failsafe took a vehicle from the GCS
    assert not paced["released"]
