"""The paper reproduction: the report regenerates, and the paper scenarios keep their headline properties.

A quick generation (point masses, shortened flights, no MAVLink, no sweeps, no figures) in a
temporary directory: if a change in the control code breaks what ``docs/paper-reproduction.md``
reports, one of these fails. The durations are long enough for the continuous readings to settle
(three robots at ~210 s, seven at ~290 s, plus the 100 s hold).
"""
from __future__ import annotations

import pytest

from gcs.paper.claims import CASES, group_of
from gcs.paper.figures import gathering_figure
from gcs.defaults import DOC_NAME
from gcs.paper.reproduce import reproduce
from gcs.paper.runs import ReproduceConfig

QUICK_DURATION_S = 450.0


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduction")
    config = ReproduceConfig(out_dir=out, model="point-mass", duration_cap_s=QUICK_DURATION_S, mavlink=False,
                             sweeps=False, figures=False, command="pytest")
    return reproduce(config), (out / DOC_NAME).read_text(encoding="utf-8")


def _checks(rep, scenario):
    run = rep.run(scenario)
    assert run is not None, scenario
    return {c.name: c for c in run.verdict.checks}


def test_the_report_has_a_row_per_scenario(quick):
    rep, doc = quick
    assert [r.case.scenario for r in rep.runs] == [c.scenario for c in CASES]
    for case in CASES:
        assert f"| `{case.scenario}` | {case.label} |" in doc
    assert "## Headline table" in doc and "## The paper's claims: which hold" in doc


@pytest.mark.parametrize("scenario", [c.scenario for c in CASES if c.group in ("three", "seven")])
def test_no_collision_and_obstacles_cleared(quick, scenario):
    rep, _ = quick
    checks = _checks(rep, scenario)
    assert checks["safety"].passed, checks["safety"].detail
    assert checks["clearance"].passed, checks["clearance"].detail


@pytest.mark.parametrize("scenario", ["paper-three-continuous", "paper-seven-continuous", "paper-three-k4-0.1",
                                      "paper-seven-k4-0.5"])
def test_continuous_readings_and_variants_gather_and_settle(quick, scenario):
    rep, _ = quick
    checks = _checks(rep, scenario)
    assert checks["joined"].passed, checks["joined"].detail
    assert checks["settle"].passed, checks["settle"].detail
    if "gather" in checks:
        assert checks["gather"].passed, checks["gather"].detail


def test_single_leader_cases_reach_the_target_at_altitude(quick):
    rep, _ = quick
    for scenario in ("paper-case1", "paper-case2"):
        checks = _checks(rep, scenario)
        assert checks["reach"].passed and checks["altitude"].passed, scenario


def test_printed_seven_robot_swarm_is_reported_failing(quick):
    rep, doc = quick
    checks = _checks(rep, "paper-seven")
    assert not checks["gather"].passed
    row = next(line for line in doc.splitlines() if line.startswith("| `paper-seven` |"))
    assert "**FAIL**" in row and "gather" in row


def test_gathering_figure_draws(quick, tmp_path):
    pytest.importorskip("matplotlib")
    rep, _ = quick
    run = rep.run("paper-seven-continuous")
    path = tmp_path / "gathering.png"
    gathering_figure(run.metrics, run.summary, group_of("seven")).savefig(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
