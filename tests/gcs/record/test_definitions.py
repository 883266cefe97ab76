"""The words a flight's metrics and the reproduction share: one rule each, the same answer from both."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.offline.simulate import simulate
from gcs.paper.flight_analysis import summarise
from gcs.record.definitions import connected_mask, first_steady_time_s, settled_time_s, steady
from gcs.scenarios.scenario import load_scenario

T = np.arange(0.0, 11.0)


def test_settled_needs_the_band_to_the_end_and_the_hold():
    pairs = np.where(T < 4, 30.0 - T, 26.5)[:, None]  # reaches 26.5 ± 1 m at t = 3 (27.0), stays
    assert settled_time_s(T, pairs, band_m=1.0, hold_s=7.0) == 3.0
    assert settled_time_s(T, pairs, band_m=1.0, hold_s=7.5) is None
    assert settled_time_s(T, np.empty((11, 0)), hold_s=0.0) is None


def test_a_pair_lost_at_the_end_is_not_tracked_and_a_gap_counts_as_outside():
    pairs = np.column_stack([np.full(11, 20.0), np.full(11, 25.0)])
    pairs[-1, 1] = np.nan  # its vehicle is inactive at the end: only pair 0 is judged
    assert settled_time_s(T, pairs, hold_s=5.0) == 0.0
    pairs[4, 0] = np.nan  # pair 0 had a vehicle inactive at t = 4
    assert settled_time_s(T, pairs, hold_s=5.0) == 5.0


def test_steady_is_relative_to_the_window_start():
    window = np.array([[20.0], [20.9], [20.5]])
    assert steady(window, band_m=1.0)
    assert not steady(window + np.array([[0.0], [0.0], [1.2]]), band_m=1.0)
    pairs = np.concatenate([np.linspace(40.0, 20.0, 5), np.full(6, 20.0)])[:, None]
    assert first_steady_time_s(T, pairs, band_m=1.0, window_s=5.0) == 4.0
    assert first_steady_time_s(T, pairs, band_m=1.0, window_s=20.0) is None


def test_gathered_is_a_connected_chain_to_the_leader():
    pos = np.array([[[0.0, 0, 0], [25.0, 0, 0], [50.0, 0, 0]],
                    [[0.0, 0, 0], [25.0, 0, 0], [80.0, 0, 0]]])
    d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=3)
    assert connected_mask(d, 30.0, leader=0).tolist() == [True, False]


def test_the_metrics_and_the_report_agree_on_settled():
    """``gcs simulate`` once printed "settled at 206 s" for a 300 s run the report called unsettled."""
    scenario = load_scenario("paper-three-continuous")
    for duration in (300.0, 400.0):
        metrics = simulate(scenario, duration_s=duration, model="point-mass").metrics
        from_metrics, from_report = metrics["formation_settled_time_s"], summarise(metrics).settled_s
        assert (from_metrics is None) == (from_report is None)
        if from_metrics is not None:
            assert metrics["sim_time_s"] - from_metrics >= metrics["settle_hold_s"]
            assert from_report == pytest.approx(from_metrics, abs=metrics["trajectory_interval_s"])
