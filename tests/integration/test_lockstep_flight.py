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
# Lock-step with the default lead repeats itself: the processes take turns, so with and
# without --busy-poll the flight repeats to the millimetre the metrics are rounded to
# (measured: ends 0.0014 m apart, closest obstacle 0.00013 m, closest pair 0.000015 m). The 50 ms lead acts one
# tick later. A paced flight is the reference a user knows, but on a loaded machine its ground
# station answers some reports late: the closest pair of a paced 10x flight moved 0.16 m on a
# CI machine while every lock-step flight kept to each other. The bounds say so.
REPEAT_GAP_M = 0.01
END_GAP_M = 0.25
METRIC_GAP_M = 0.1
PACED_END_GAP_M = 0.5
PACED_METRIC_GAP_M = 0.3
STREAMS = ("--stream", "HEARTBEAT=1", "--stream", "SYS_STATUS=1", "--stream", "ATTITUDE=5",
           "--stream", "LOCAL_POSITION_NED=20")
METRICS = ("min_pair_distance_m", "min_obstacle_distance_m")


def _fly(processes, tmp_path, *fleet_args: str, gcs_args: tuple[str, ...] = (),
         may_lag: bool = False) -> tuple[dict, str]:
    """Fly once; ``may_lag``: a flight whose verdict fails on lag alone still counts (exit 3)."""
    sitl = start_sitl(processes, tmp_path, "--scenario", SCENARIO, *STREAMS, *fleet_args, count=3)
    flight = run_gcs(processes, tmp_path, "run", SCENARIO, "--base-port", str(sitl.base_port), "--duration",
                     f"{DURATION_S:g}", "--no-dashboard", *gcs_args, timeout_s=GCS_RUN_TIMEOUT_S,
                     metrics_name=f"metrics-{sitl.base_port}.json")
    assert flight.metrics is not None, flight.stderr
    failed = flight.metrics["verdict"]["failed"]
    assert (flight.returncode, failed) == (0, []) or (may_lag and (flight.returncode, failed) == (3, ["lag"])), \
        flight.stderr
    sitl.process.terminate()
    sitl.process.wait(30)
    summary = (tmp_path / f"sitl-{sitl.base_port}.err").read_text()
    return flight.metrics, summary


def _gaps_m(a: dict, b: dict) -> tuple[float, dict[str, float]]:
    """(largest distance between the two flights' vehicles at the end, m; each metric's difference, m)."""
    end = np.linalg.norm(np.array(a["trajectory"][-1]["pos_m"]) - np.array(b["trajectory"][-1]["pos_m"]), axis=1)
    return float(end.max()), {key: abs(a[key] - b[key]) for key in METRICS}


def test_lockstep_flight_repeats_and_matches_the_paced_one(processes, tmp_path):
    """The default lead (one tick) with and without both processes polling their sockets
    (``--busy-poll``, as the speed-up benchmark's fastest runs do), the 50 ms lead, and a
    flight paced at 10x real time."""
    flights = {}
    for lead, poll in (("0.025", ()), ("0.025", ("--busy-poll",)), ("0.05", ())):
        # The 50 ms lead lets the fleet send its next report before a slow ground station has
        # answered the last one: on a loaded machine the verdict fails it on lag, as it should.
        locked, summary = _fly(processes, tmp_path, "--lockstep", "--lockstep-lead", lead, *poll, gcs_args=poll,
                               may_lag=lead == "0.05")
        # It ran in lock-step. How fast is python -m benchmarks.speedup's figure, not this test's: on a
        # busy machine (two CPU-bound processes beside the suite) it ran at 8.78x, slower than the reference.
        assert re.search(r"lock-step at [\d.]+x", summary), summary
        assert locked["sim_time_s"] == pytest.approx(DURATION_S)
        assert locked["setpoints_sent"] == 3 * round(DURATION_S * 20)
        assert not locked["released"]  # no failsafe took a vehicle from the GCS
        flights[lead, poll] = locked
    reference = flights["0.025", ()]
    end, metrics = _gaps_m(flights["0.025", ("--busy-poll",)], reference)
    assert end < REPEAT_GAP_M and max(metrics.values()) < REPEAT_GAP_M, (end, metrics)
    end, metrics = _gaps_m(flights["0.05", ()], reference)
    assert end < END_GAP_M and max(metrics.values()) < METRIC_GAP_M, (end, metrics)

    paced, _ = _fly(processes, tmp_path, "--speedup", "10", may_lag=True)  # a paced fleet does not wait
    assert paced["setpoints_sent"] == reference["setpoints_sent"] and not paced["released"]
    end, metrics = _gaps_m(paced, reference)
    assert end < PACED_END_GAP_M and max(metrics.values()) < PACED_METRIC_GAP_M, (end, metrics)
