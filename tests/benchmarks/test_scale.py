"""The scale benchmark flies both codecs on the same fleet and says which held real time."""
from __future__ import annotations

import pytest

from benchmarks import pair, scale


def _result(**changes) -> pair.PairResult:
    base = dict(vehicles=3, sim_s=100.0, wall_s=100.0, rtf=1.0, lowest_window_rtf=1.0, sent_per_vehicle_hz=26.7,
                setpoint_hz=20.0, longest_gap_s=0.1, fed=3, fleet_cpu_s=1.0, gcs_cpu_s=1.0, fleet_rss_mb=100.0,
                gcs_wall_s=110.0, gcs_exit=0, gcs_tail="", metrics={"verdict": {"passed": True, "failed": []}})
    return pair.PairResult(**{**base, **changes})


def test_real_time_is_held_only_by_a_clean_flight_at_full_rate():
    assert scale.held(_result())
    assert not scale.held(_result(rtf=0.97))
    assert not scale.held(_result(setpoint_hz=18.9))
    assert not scale.held(_result(behind_warnings=1))
    # A broken property is the verdict's to say, not real time's.
    assert scale.held(_result(gcs_exit=3, metrics={"verdict": {"passed": False, "failed": ["safety_distance"]}}))
    assert not scale.held(_result(gcs_exit=1, metrics=None))
    assert scale.verdict({"verdict": {"passed": False, "failed": ["safety_distance"]}}) == "failed: safety_distance"
    assert not scale.held(_result(metrics={"released": {"v3": "disarmed"}, "verdict": {"passed": True, "failed": []}}))


@pytest.mark.slow
def test_both_codecs_fly_the_same_small_fleet_and_their_ratio_is_noted():
    table = scale.measure(counts=(3,), duration_s=10.0)
    rows = [dict(zip(table.columns, row)) for row in table.rows]
    assert [row["codec"] for row in rows] == ["batch", "pymavlink"]
    for row in rows:
        assert row["held real time"] == "yes", table.notes
        assert row["verdict"] == row["offline verdict"] == "passed"
        assert float(row["fleet CPU-s/vehicle/sim-s"]) > 0 and float(row["gcs CPU-s/vehicle/sim-s"]) > 0
        assert float(row["gcs peak RSS"].removesuffix(" MB")) > 20
    assert any(note.startswith("N = 3, batch / pymavlink: the fleet's cost") for note in table.notes)
    assert "largest N of 3 that held real time with batch: 3" in table.notes
