"""The paper's control form over MAVLink: ``gcs run --setpoints position`` against ``sitl-fleet``.

Case 2 (one leader, a target at 0.36 m/s), flown in lock-step (sim time follows the ground
station's setpoints, so the result does not depend on the machine's load) once in each form,
each with a ``.tlog``. From the ground station's log: every formation setpoint carries the form's
type_mask, and the leader's lag behind its setpoints is the set-point regulator's
(λ3+λ4)v/(1+λ3λ4) of eq. (37) in the paper's form, and none with feed-forward.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from gcs.flight.setpoint_track import leader_track
from gcs.flight.setpoints import SETPOINT_TYPE_MASKS
from gcs.offline.simulate import position_loop_gains
from gcs.paper.dynamics import regulator_lag
from gcs.record.setpoint_lag import setpoint_lag
from tests.fleet_process import GCS_RUN_TIMEOUT_S
from tests.integration.conftest import run_gcs, start_sitl

pytestmark = pytest.mark.slow  # two loopback flights

SCENARIO = "paper-case2"
DURATION_S = 150.0
RATE_HZ = 20.0
WINDOW_S = 100.0  # the lag is averaged over the flight's last this much


def _fly(processes, tmp_path: Path, form: str) -> tuple[dict, Path]:
    sitl = start_sitl(processes, tmp_path, "--scenario", SCENARIO, "--lockstep", count=1)
    tlog = tmp_path / f"{form}.tlog"
    flight = run_gcs(processes, tmp_path, "run", SCENARIO, "--base-port", str(sitl.base_port), "--duration",
                     f"{DURATION_S:g}", "--no-dashboard", "--setpoints", form, "--tlog", str(tlog),
                     timeout_s=GCS_RUN_TIMEOUT_S, metrics_name=f"{form}.json")
    assert flight.returncode == 0, flight.stderr
    assert flight.metrics is not None and not flight.metrics["released"]
    return flight.metrics, tlog


def test_position_setpoints_fly_the_papers_regulator_and_full_ones_feed_forward(processes, tmp_path):
    lags = {}
    for form in ("full", "position"):
        metrics, tlog = _fly(processes, tmp_path, form)
        assert metrics["setpoints"] == form
        track = leader_track(tlog)
        assert track.tick_s == pytest.approx(1.0 / RATE_HZ)
        assert len(track.type_masks) == round(DURATION_S * RATE_HZ)  # every tick's setpoint, paired
        assert set(track.type_masks) == {SETPOINT_TYPE_MASKS[form]}
        lag = setpoint_lag(track.setpoints_m, track.positions_m, tick_s=track.tick_s, window_s=WINDOW_S)
        assert lag is not None and lag.ticks == round(WINDOW_S * RATE_HZ)
        assert 0.2 < lag.speed_mps < 0.6  # closing on the 0.36 m/s target: a moving setpoint
        expected = regulator_lag(*position_loop_gains(), lag.speed_mps, track.tick_s).expected_m(
            feed_forward=form == "full")
        assert lag.lag_m == pytest.approx(expected, abs=0.02), (form, lag, expected)
        lags[form] = lag.lag_m
    assert lags["position"] > lags["full"] + 0.2
