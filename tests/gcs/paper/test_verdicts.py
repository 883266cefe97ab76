"""Judging runs against the paper: checks, the paper's statements and a MAVLink flight's troubles, as objects."""
from __future__ import annotations

from dataclasses import replace

from gcs.paper.claims import CLAIM_SLACK
from gcs.paper.verdicts import Outcome, flight_troubles
from tests.gcs.paper.synthetic import HELD, SEVEN, STATEMENTS, case_run, gap_warnings, reproduction


def test_a_run_that_never_gathers_fails_joined_gather_and_settle():
    verdict = case_run("paper-seven", SEVEN).verdict
    assert not verdict.passed
    assert [c.name for c in verdict.failed] == ["joined", "gather", "settle"]
    gather = next(c for c in verdict.checks if c.name == "gather")
    assert gather.measured is None and gather.bound == CLAIM_SLACK * 100.0
    assert gather.detail == "gathered at never (paper ~100 s)"
    assert verdict.holds("safety") and verdict.holds("clearance") and verdict.holds("reach")


def test_a_variant_names_the_checks_it_fixes():
    base = case_run("paper-seven", SEVEN).verdict
    fixed = case_run("paper-seven", replace(SEVEN, gathered_s=90.0, gathered_from_s=90.0)).verdict
    assert fixed.newly_passed(base) == ("joined", "gather")


def test_the_paper_statements_are_counted_from_their_outcomes():
    claims = reproduction().claims
    assert len(claims.items) == STATEMENTS and claims.held == HELD
    outcomes = {v.statement: v.outcome for v in claims.items}
    assert outcomes["Case 2, \"the trajectory of the leader is always to reach the trajectory of the target\""] \
        is Outcome.HOLDS
    assert outcomes["Seven robots, one obstacle, `paper-seven` (as printed), obstacles passed at ~500 s"] \
        is Outcome.HOLDS
    assert outcomes["Seven robots, one obstacle, `paper-seven` (as printed), \"members have found their swarm\" "
                    "by ~100 s"] is Outcome.FAILS


def test_setpoint_gap_warnings_make_a_flight_lag():
    troubles = flight_troubles(error=None, setpoint_gap_warnings=gap_warnings(0.6, 1.7), metrics=None)
    assert [(t.kind, t.reason) for t in troubles] == [("lag", "2 ground-station lag warnings (gaps up to 1.70 s)")]
    assert flight_troubles(error=None, setpoint_gap_warnings=(), metrics={"trajectory": []}) == ()


def test_released_and_inactive_vehicles_are_troubles():
    metrics = {"released": {"px4-3": "left OFFBOARD"}, "trajectory": [{"active": [True, False]}, {"active": [True]}]}
    troubles = flight_troubles(error="interrupted", setpoint_gap_warnings=(), metrics=metrics)
    assert [t.kind for t in troubles] == ["error", "released", "stale"]
    assert troubles[2].reason == "1 trajectory samples with an inactive vehicle"
