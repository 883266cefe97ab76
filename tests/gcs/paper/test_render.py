"""The report is written from the reproduction's objects: verdict counts, failing checks, MAVLink troubles."""
from __future__ import annotations

from gcs.paper.render import render
from tests.gcs.paper.synthetic import HELD, STATEMENTS, lagging_mavlink_run, reproduction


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
