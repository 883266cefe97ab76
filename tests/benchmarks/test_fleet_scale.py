"""The fleet-scale benchmark sees a flight that failed: a vehicle lost, the ground station behind."""
from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import fleet_scale, pair
from benchmarks.fleet_scale import TARGET_STREAMS
from gcs.flight.lag import WINDOW_TICKS, AnswerLag
from gcs.scenarios.grid import grid_scenario_toml

PERIOD_S = 0.05


def test_the_behind_warning_it_counts_is_the_one_gcs_run_gives():
    lag = AnswerLag(PERIOD_S)
    said = [lag.note(k * PERIOD_S, (k + 1) * PERIOD_S) for k in range(2 * WINDOW_TICKS)]
    assert any(message is not None and pair.BEHIND_WARNING in message for message in said)


def test_a_row_is_labelled_with_what_it_flies():
    assert fleet_scale.flown_as([100]) == "one formation: one sitl-fleet, one gcs run"
    assert fleet_scale.flown_as([250, 250]).startswith("2 formations of 250 + 250 at once, each its own sitl-fleet")


@pytest.mark.slow
def test_a_clean_flight_is_a_row_that_flew_with_every_vehicle_fed_to_the_end():
    table = fleet_scale.measure(counts=(3,), duration_s=10.0)
    row = dict(zip(table.columns, table.rows[0]))
    assert row["outcome"] == "flew", table.notes
    assert row["flown as"] == "one formation: one sitl-fleet, one gcs run"
    assert float(row["setpoints/vehicle (lowest)"].removesuffix(" Hz")) >= 19.9
    assert row["fell behind"] == "0 times"


@pytest.mark.slow
def test_a_vehicle_lost_in_formation_fails_the_flight_and_lowers_its_setpoint_rate(tmp_path: Path):
    # The third vehicle's radio goes silent for good 30 s after it armed, in the formation's first
    # half: gcs run flies on with two and exits 0, which alone the benchmark took for a success.
    scenario = tmp_path / "grid-3.toml"
    scenario.write_text(grid_scenario_toml(count=3, duration_s=40.0), encoding="utf-8")
    running = pair.start(tmp_path, "lost", scenario, 3, speedup=2.0, streams=TARGET_STREAMS,
                         fleet_args=("--kill", "3@+30"))
    try:
        result = pair.finish(running, timeout_s=300.0)
    finally:
        for process in (running.gcs, running.fleet):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert "lost: 1 of 3 vehicles" in result.problems(), result.gcs_tail
    # Fed from its first setpoint to the fleet's last, the killed vehicle's rate is well under 20 Hz.
    assert result.setpoint_hz is not None and result.setpoint_hz < 19.0
    assert result.longest_gap_s is not None and result.longest_gap_s > 5.0


def _flight(metrics: dict | None, *, fed: int = 3, gcs_exit: int = 0, behind: int = 0) -> pair.PairResult:
    return pair.PairResult(vehicles=3, sim_s=100.0, wall_s=100.0, rtf=1.0, lowest_window_rtf=1.0,
                           sent_per_vehicle_hz=26.7, setpoint_hz=20.0, longest_gap_s=0.1, fed=fed, fleet_cpu_s=1.0,
                           gcs_cpu_s=1.0, fleet_rss_mb=170.0, gcs_wall_s=100.0, gcs_exit=gcs_exit, gcs_tail="",
                           metrics=metrics, behind_warnings=behind)


def test_problems_read_the_metrics_verdict_released_and_lost_vehicles():
    clean = {"events": [{"t_s": 3.0, "event": "rejoined", "vehicle": 1}], "released": {}}
    assert _flight(clean).problems() == []
    assert _flight(clean | {"verdict": {"passed": True, "failed": [], "checks": {}}}).problems() == []
    failed = {"events": [{"t_s": 3.0, "event": "lost", "vehicle": 1}, {"t_s": 4.0, "event": "lost", "vehicle": 1}],
              "released": {"v2": "disarmed by the pilot"},
              "verdict": {"passed": False, "failed": ["safety_distance", "lag"], "checks": {}}}
    assert _flight(failed, fed=2, gcs_exit=3, behind=2).problems() == [
        "gcs run exited 3", "1 of 3 vehicles got no setpoint", "lost: 1 of 3 vehicles", "released: 1 of 3 vehicles",
        "verdict failed: safety_distance, lag", "said 2 time(s) it fell behind the vehicles"]
    assert _flight(None).problems() == ["no metrics"]
