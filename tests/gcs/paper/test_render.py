"""The report is written from the reproduction's objects: verdict counts, failing checks, MAVLink troubles,
the setpoint forms."""
from __future__ import annotations

from gcs.paper.render import render
from gcs.paper.runs import MavlinkRun, PositionFormRun
from gcs.record.setpoint_lag import SetpointLag
from tests.gcs.paper.synthetic import CASE2, HELD, STATEMENTS, lagging_mavlink_run, reproduction


def _row(doc: str, start: str) -> str:
    return next(line for line in doc.splitlines() if line.startswith(start))


def test_the_report_counts_the_verdicts_and_names_a_failing_check():
    rep = reproduction()
    doc = render(rep)
    assert f"{HELD} of {STATEMENTS} statements hold; the others fail or their timing differs, as marked." in doc
    assert "obstacles passed at ~500 s: holds. Measured: obstacle 1 closest at 480 s (40.0 m, vehicle 3" in doc
    assert "\"members have found their swarm\" by ~100 s: **fails**. Gathered: never (paper ~100 s)" in doc
    assert "**FAIL**: joined, gather, settle |" in _row(doc, "| `paper-seven` | as printed |")
    assert "PASS |" in _row(doc, "| `paper-case2` | Table I |")
    assert ("`paper-seven` fails: joined (a member is not linked to the leader at the end); gather (gathered at "
            "never (paper ~100 s)); settle (settled at never (paper ~700 s)).") in doc


def test_a_mavlink_flight_with_setpoint_gap_warnings_is_reported_lagging():
    mav = lagging_mavlink_run()
    assert mav.lagging and mav.discarded is not None and mav.discarded.lagging
    doc = render(reproduction(seven_mavlink=mav))
    row = _row(doc, "| `paper-seven` | 900 | 2.86 | 300 |")
    assert row.endswith("| 2 ground-station lag warnings (gaps up to 1.30 s); retried; first attempt at 5.71x: "
                        "3 ground-station lag warnings (gaps up to 2.40 s) |")
    assert "| 0.250 | **FAIL**: joined, gather, settle |" in row


def test_the_setpoint_forms_are_shown_side_by_side_with_the_predicted_lag():
    rep = reproduction()
    case2 = rep.run("paper-case2")
    case2.metrics = {"rate_hz": 20.0, "sim_time_s": 600.0, "leader_setpoint_lag_m": -0.009}
    case2.mavlink = MavlinkRun(metrics={}, error=None, speedup=20.0, duration_s=600.0, wall_time_s=30.0,
                               setpoint_lag=SetpointLag(lag_m=0.003, speed_mps=0.361, ticks=2000))
    case2.position_form = PositionFormRun(
        metrics={"leader_setpoint_lag_m": 0.351}, summary=CASE2, wall_time_s=2.0,
        mavlink=MavlinkRun(metrics=None, error="sitl-fleet exited with code 1", speedup=20.0, duration_s=600.0,
                           wall_time_s=1.0, setpoints="position"))
    doc = render(rep)
    assert "e = 0.361 m" in doc  # (λ3+λ4)|v_t|/(1+λ3λ4) = 2 × 0.361 / 2
    assert "v dt/2 = 0.009 m" in doc
    assert _row(doc, "| full (default) |") == ("| full (default) | -0.009 | -0.009 | 0.003 at 0.361 m/s (20x) "
                                               "| 300 s | 0.400 |")
    assert _row(doc, "| position (paper) |") == ("| position (paper) | 0.352 | 0.351 | – (sitl-fleet exited with code 1) "
                                                 "| 300 s | 0.400 |")
