"""Metrics on hand-made trajectories whose answers are known."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from gcs.record.definitions import settled_time_s, steady
from gcs.record.metrics import HISTORY_BLOCK_ROWS, MetricsRecorder

TIMES = np.arange(0.0, 10.01, 0.5)


def positions(t: float, *, dip: bool) -> np.ndarray:
    """Vehicle 1 closes from 30 m to 20 m of vehicle 0 until t = 5; vehicle 2 stays 25 m away
    except, with ``dip``, one sample at t = 7 at 12 m. Vehicle 0 climbs 9.0, 9.6, 10.2, 10."""
    z0 = {0.0: 9.0, 0.5: 9.6, 1.0: 10.2}.get(t, 10.0)
    x1 = 30.0 - 2.0 * t if t <= 5.0 else 20.0
    y2 = 12.0 if dip and t == 7.0 else 25.0
    return np.array([[0.0, 0.0, z0], [x1, 0.0, 10.0], [0.0, y2, 10.0]])


def run(*, dip: bool, settle_hold_s: float = 2.0) -> dict:
    recorder = MetricsRecorder(scenario="hand", vehicles=3, z_d_m=10.0, settle_hold_s=settle_hold_s)
    for t in TIMES:
        recorder.count_telemetry(3)
        recorder.record(float(t), positions(float(t), dip=dip), target_pos_m=[3.0, 4.0, 10.0], leader=0,
                        tilt_rad=np.array([0.0, math.radians(t), 0.1]),
                        obstacle_pos_m=np.array([[50.0, 0.0, 10.0]]))
        recorder.count_setpoints(3)
    return recorder.result()


def test_metrics_of_a_known_trajectory():
    m = run(dip=False)
    assert m["scenario"] == "hand"
    assert m["vehicles"] == 3
    assert m["sim_time_s"] == 10.0
    assert m["leader_target_distance_final_m"] == pytest.approx(5.0)
    assert m["min_pair_distance_m"] == pytest.approx(20.0)
    assert m["min_obstacle_distance_m"] == pytest.approx(20.0)  # vehicle 1 at t = 0
    assert m["pair_distance_final_m"] == pytest.approx({"0-1": 20.0, "0-2": 25.0, "1-2": math.hypot(20, 25)})
    # Pair 0-1 is within 1 m of 20 from x1 = 21, t = 4.5; pair 1-2 earlier (x1 < 21.57).
    assert m["formation_settled_time_s"] == 4.5
    # Every vehicle is within 0.5 m of z_d from t = 0.5 (9.6 m); the 1 m error at t = 0 is before.
    assert m["max_altitude_error_m"] == pytest.approx(0.4)
    assert m["max_tilt_deg"] == pytest.approx(10.0)
    assert m["setpoints_sent"] == 3 * len(TIMES)
    assert m["telemetry_received"] == 3 * len(TIMES)
    json.dumps(m)


def test_a_late_dip_delays_settling_and_sets_the_minimum():
    m = run(dip=True)
    assert m["min_pair_distance_m"] == pytest.approx(12.0)
    assert m["formation_settled_time_s"] == 7.5
    assert m["settle_hold_s"] == 2.0
    # Settled at 7.5 s, 2.5 s before the end: not settled when the hold must be 3 s.
    assert run(dip=True, settle_hold_s=3.0)["formation_settled_time_s"] is None


def test_trajectory_is_downsampled_to_one_second_and_keeps_the_end():
    m = run(dip=False)
    trajectory = m["trajectory"]
    assert [entry["t_s"] for entry in trajectory] == [float(t) for t in range(11)]
    assert trajectory[3]["pos_m"][1] == [24.0, 0.0, 10.0]
    assert trajectory[3]["target_m"] == [3.0, 4.0, 10.0]
    assert trajectory[3]["obstacles_m"] == [[50.0, 0.0, 10.0]]
    assert trajectory[3]["active"] == [True, True, True]

    recorder = MetricsRecorder(scenario="odd", vehicles=1, z_d_m=10.0)
    for t in (0.0, 0.7, 1.4, 2.1):
        recorder.record(t, np.zeros((1, 3)), target_pos_m=np.zeros(3), leader=0)
    assert [entry["t_s"] for entry in recorder.result()["trajectory"]] == [0.0, 1.4, 2.1]


def test_settled_only_if_it_holds_long_enough_before_the_end():
    def settled(hold_s: float) -> float | None:
        recorder = MetricsRecorder(scenario="drift", vehicles=2, z_d_m=10.0, settle_hold_s=hold_s)
        for t in range(20):  # closes at 2 m/s until t = 15, then holds 20 m
            recorder.record(float(t), np.array([[0.0, 0.0, 10.0], [20.0 + 2.0 * max(0, 15 - t), 0.0, 10.0]]),
                            target_pos_m=np.zeros(3), leader=0)
        return recorder.result()["formation_settled_time_s"]

    assert settled(4.0) == 15.0
    assert settled(5.0) is None
    assert settled(100.0) is None  # the default hold: a 20 s run never settles


def test_single_vehicle_has_no_pair_metrics():
    recorder = MetricsRecorder(scenario="solo", vehicles=1, z_d_m=10.0)
    recorder.record(0.0, np.array([[0.0, 0.0, 0.0]]), target_pos_m=[30.0, 20.0, 10.0], leader=0)
    m = recorder.result()
    assert m["min_pair_distance_m"] is None
    assert m["pair_distance_final_m"] == {}
    assert m["formation_settled_time_s"] is None
    assert m["min_obstacle_distance_m"] is None
    assert m["max_altitude_error_m"] is None  # never came within 0.5 m of z_d
    assert m["max_tilt_deg"] is None
    assert m["leader_target_distance_final_m"] == pytest.approx(math.sqrt(30 ** 2 + 20 ** 2 + 10 ** 2))
    json.dumps(m)


def test_inactive_vehicles_are_left_out():
    recorder = MetricsRecorder(scenario="lost", vehicles=3, z_d_m=10.0, settle_hold_s=4.0)
    lost = np.array([True, True, False])
    for t in range(5):
        # Vehicle 2 is lost and its stale position sits on vehicle 0.
        pos = np.array([[0.0, 0.0, 10.0], [20.0, 0.0, 10.0], [0.0, 0.0, 10.0]])
        recorder.record(float(t), pos, target_pos_m=np.zeros(3), leader=0, active=lost,
                        obstacle_pos_m=np.array([[1.0, 0.0, 10.0]]) if t == 0 else np.array([[60.0, 0.0, 10.0]]))
    m = recorder.result()
    assert m["min_pair_distance_m"] == pytest.approx(20.0)
    assert m["pair_distance_final_m"]["0-2"] is None
    assert m["formation_settled_time_s"] == 0.0
    assert m["min_obstacle_distance_m"] == pytest.approx(1.0)


def test_samples_must_be_in_time_order_and_shaped():
    recorder = MetricsRecorder(scenario="x", vehicles=2, z_d_m=10.0)
    recorder.record(1.0, np.zeros((2, 3)), target_pos_m=np.zeros(3), leader=0)
    with pytest.raises(ValueError, match="time order"):
        recorder.record(0.5, np.zeros((2, 3)), target_pos_m=np.zeros(3), leader=0)
    with pytest.raises(ValueError, match="pos_m"):
        recorder.record(2.0, np.zeros((3, 3)), target_pos_m=np.zeros(3), leader=0)
    with pytest.raises(ValueError, match="no samples"):
        MetricsRecorder(scenario="x", vehicles=2, z_d_m=10.0).result()


def test_a_history_longer_than_its_blocks_is_judged_as_one_matrix():
    # Settled and steady from the blocks equal the definitions over the whole (samples, pairs)
    # matrix, wherever the last excursion falls: inside a block, on a boundary, in the last one.
    rng = np.random.default_rng(7)
    samples = 3 * HISTORY_BLOCK_ROWS + 17
    t = np.arange(samples) * 0.05
    for last_excursion in (5, HISTORY_BLOCK_ROWS - 1, HISTORY_BLOCK_ROWS, 2 * HISTORY_BLOCK_ROWS + 3, samples - 2):
        recorder = MetricsRecorder(scenario="blocks", vehicles=4, z_d_m=10.0, settle_hold_s=1.0)
        base = rng.uniform(-30.0, 30.0, (4, 3))
        history = []
        for k, t_s in enumerate(t):
            pos = base + rng.uniform(-0.05, 0.05, (4, 3))
            if k == last_excursion:
                pos[2] += 5.0
            recorder.record(float(t_s), pos, target_pos_m=np.zeros(3), leader=0)
            history.append(pdist(pos))
        pairs = np.asarray(history, dtype=np.float32)
        assert recorder.settled_time_s() == settled_time_s(t, pairs, band_m=recorder.settle_band_m, hold_s=1.0)
        window_s = 10.0
        start = int(np.searchsorted(t, t[-1] - window_s))
        assert recorder.steady_over(window_s) == steady(pairs[start:], band_m=recorder.settle_band_m)
