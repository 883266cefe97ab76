"""The paper reproduction: the report regenerates, and the paper scenarios keep their headline properties.

A quick generation (point masses, shortened flights, no MAVLink, no sweeps, no figures) in a
temporary directory: if a change in the control code breaks what ``docs/paper-reproduction.md``
reports, one of these fails. The durations are long enough for the continuous readings to settle
(three robots at ~210 s, seven at ~290 s, plus the 100 s hold).
"""
from __future__ import annotations

import numpy as np
import pytest

from gcs.paper.flight_analysis import (Track, accompanied_mask, connected_mask, first_steady_time_s, hexagon_distances_m,
                                 settled_time_s)
from gcs.defaults import DOC_NAME
from gcs.paper.reproduce import CASES, ReproduceConfig, leader_dynamics, mavlink_speedup, reproduce
from gcs.formation.potential import DEFAULT_FIELD
from gcs.paper.sweeps import jittered_swarm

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
    return {c.name: c for c in run.checks}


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


def test_leader_dynamics_of_table_1():
    dyn = leader_dynamics(DEFAULT_FIELD, 0.3606)
    assert dyn.closing_mps == pytest.approx(0.625)
    assert dyn.slow_time_constant_s == pytest.approx(78.7, abs=0.1)
    assert dyn.absolute_damping_lag_m == pytest.approx(28.85, abs=0.01)


def test_mavlink_speedup_shares_the_budget():
    assert mavlink_speedup(1) == 20.0
    assert mavlink_speedup(7) == pytest.approx(40.0 / 7)
    assert mavlink_speedup(1000) == 1.0


def _track(pos):
    pos = np.asarray(pos, dtype=float)
    t = np.arange(pos.shape[0], dtype=float)
    return Track(t_s=t, pos_m=pos, target_m=np.zeros((len(t), 3)), obstacles_m=np.zeros((len(t), 0, 3)), leader=0)


def test_gathered_needs_a_connected_chain_to_the_leader():
    # Leader at 0; members 1 and 2 are 20 m apart from each other but 100 m from the leader.
    apart = [[0, 0, 0], [100, 0, 0], [120, 0, 0]]
    chained = [[0, 0, 0], [25, 0, 0], [50, 0, 0]]
    track = _track([apart, chained])
    assert accompanied_mask(track, 30.0).tolist() == [True, True]
    assert connected_mask(track, 30.0).tolist() == [False, True]


def test_settled_needs_the_hold():
    # A pair closing from 40 m to 20 m over 10 s, then still.
    d = np.concatenate((np.linspace(40, 20, 11), np.full(200, 20.0)))
    pos = np.zeros((d.size, 2, 3))
    pos[:, 1, 0] = d
    track = _track(pos)
    assert settled_time_s(track, band_m=1.0, hold_s=100.0) == pytest.approx(10.0)
    assert settled_time_s(track, band_m=1.0, hold_s=500.0) is None
    assert first_steady_time_s(track, band_m=1.0, window_s=100.0) == pytest.approx(10.0)


def test_hexagon_has_twelve_pairs_at_r0():
    d = hexagon_distances_m(20.0)
    assert d.size == 21 and np.isclose(d, 20.0).sum() == 12 and np.isclose(d, 40.0).sum() == 3


def test_jittered_swarm_is_seeded_and_starts_apart():
    a, b = jittered_swarm(15, seed=3), jittered_swarm(15, seed=3)
    np.testing.assert_array_equal(a.initial_positions_m, b.initial_positions_m)
    assert not np.array_equal(a.initial_positions_m, jittered_swarm(15, seed=4).initial_positions_m)
    p = a.initial_positions_m
    d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(15, 1)]
    assert d.min() > a.field.r_alpha_m  # no member pair in N^α at t = 0


def test_gathering_figure_draws(quick, tmp_path):
    pytest.importorskip("matplotlib")
    from gcs.paper.reproduce import gathering_figure, group_of

    rep, _ = quick
    run = rep.run("paper-seven-continuous")
    path = tmp_path / "gathering.png"
    gathering_figure(run.metrics, run.summary, group_of("seven")).savefig(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
