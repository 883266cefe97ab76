"""``gcs sweep`` as a user runs it: real processes (the command, its worker pool, a local Dask
cluster of worker processes), the table checked against the same points flown one by one."""
from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from benchmarks.common import reap
from gcs.offline.simulate import simulate
from gcs.study.spec import load_study, point_scenario

STUDY = """\
scenario = "paper-three"
duration_s = 40.0
[grid]
"field.k4" = [0.05, 0.2]
"target.speed_mps" = [0.18, 0.72]
"""
COMPARED = ("min_pair_distance_m", "min_obstacle_distance_m", "leader_target_distance_final_m", "setpoints_sent")
TIMEOUT_S = 300.0


def _write(tmp_path: Path, text: str = STUDY) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs", "sweep", *args], capture_output=True, text=True,
                          timeout=TIMEOUT_S)


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return {row["point"]: row for row in csv.DictReader(handle)}


def _without_wall_time(rows: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    return {key: {k: v for k, v in row.items() if k != "wall_time_s"} for key, row in rows.items()}


def _matches_one_by_one(spec_path: Path, rows: dict[str, dict[str, str]]) -> None:
    spec = load_study(spec_path)
    assert set(rows) == {p.key for p in spec.points}
    for point in spec.points:
        alone = simulate(point_scenario(spec.base, point), duration_s=spec.duration_s, model=spec.model).metrics
        row = rows[point.key]
        for axis, value in point.params.items():
            assert float(row[axis]) == value
        for name in COMPARED:
            assert float(row[name]) == alone[name], (point.params, name)  # offline flights are deterministic
        assert row["verdict_passed"] == str(alone["verdict"]["passed"])


def test_a_study_on_local_workers_matches_its_points_flown_one_by_one_and_resumes(tmp_path):
    spec_path = _write(tmp_path)
    flown = _sweep(str(spec_path), "--workers", "2", "--plots", str(tmp_path / "plots"))
    assert flown.returncode == 0, flown.stderr
    assert "on 2 local worker processes" in flown.stdout and "flew 4 points" in flown.stdout
    table = tmp_path / "study.csv"
    rows = _rows(table)
    _matches_one_by_one(spec_path, rows)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["field.k4.png", "target.speed_mps.png"]

    # An interrupted study: the table lost its last two rows. The second run flies only those.
    lines = table.read_text(encoding="utf-8").splitlines(keepends=True)
    table.write_text("".join(lines[:-2]), encoding="utf-8")
    resumed = _sweep(str(spec_path), "--workers", "1")
    assert resumed.returncode == 0, resumed.stderr
    assert "flew 2 points" in resumed.stdout and "2 were already in the table" in resumed.stdout
    assert _without_wall_time(_rows(table)) == _without_wall_time(rows)


def test_a_point_that_breaks_a_property_is_in_the_table_and_the_exit_status(tmp_path):
    # r0^alpha = 5 m: the swarm gathers closer than the 10 m safety distance.
    spec_path = _write(tmp_path, STUDY.replace('"field.k4" = [0.05, 0.2]', '"field.r0_alpha_m" = [5.0, 20.0]'))
    flown = _sweep(str(spec_path), "--workers", "1")
    assert flown.returncode == 3, flown.stderr
    assert "2 of 4 points broke a property" in flown.stderr
    failed = [row for row in _rows(tmp_path / "study.csv").values() if row["verdict_passed"] == "False"]
    assert {row["field.r0_alpha_m"] for row in failed} == {"5.0"}
    assert {row["verdict_failed"] for row in failed} == {"safety_distance"}


def test_a_table_of_another_study_is_refused_untouched(tmp_path):
    spec_path = _write(tmp_path)
    table = tmp_path / "study.csv"
    table.write_text("point,field.k_lt\nabc,0.5\n", encoding="utf-8")
    refused = _sweep(str(spec_path), "--workers", "1")
    assert refused.returncode == 2 and "are not this study's" in refused.stderr
    assert table.read_text(encoding="utf-8") == "point,field.k_lt\nabc,0.5\n"


def test_bad_arguments_are_one_line(tmp_path):
    missing = _sweep(str(tmp_path / "nope.toml"))
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1 and "cannot read study file" in missing.stderr
    unreachable = _sweep(str(_write(tmp_path)), "--scheduler", "tcp://127.0.0.1:1")
    assert unreachable.returncode == 1 and "cannot reach the Dask scheduler" in unreachable.stderr


@pytest.mark.slow  # a Dask cluster's start-up
def test_a_study_on_a_dask_cluster_matches_its_points_flown_one_by_one(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec_path = _write(tmp_path)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        flown = _sweep(str(spec_path), "--scheduler", cluster.scheduler_address)
    assert flown.returncode == 0, flown.stderr
    assert f"on the Dask scheduler at {cluster.scheduler_address} (2 workers)" in flown.stdout
    _matches_one_by_one(spec_path, _rows(tmp_path / "study.csv"))


@pytest.mark.slow  # flights long enough to interrupt
def test_an_interrupted_study_keeps_its_rows_and_the_next_run_flies_the_rest(tmp_path):
    spec_path = _write(tmp_path, STUDY.replace("duration_s = 40.0", "duration_s = 300.0"))
    table = tmp_path / "study.csv"
    process = subprocess.Popen([sys.executable, "-m", "gcs", "sweep", str(spec_path), "--workers", "1"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not (table.exists() and len(table.read_text(encoding="utf-8").splitlines()) >= 2):
            assert process.poll() is None and time.monotonic() < deadline, process.communicate()
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
    finally:
        reap(process)
    assert process.returncode == 130, stderr
    assert "run the same command again" in stderr
    kept = len(_rows(table))
    assert 1 <= kept < 4
    resumed = _sweep(str(spec_path), "--workers", "2")
    assert resumed.returncode == 0, resumed.stderr
    assert f"flew {4 - kept} points" in resumed.stdout
    _matches_one_by_one(spec_path, _rows(table))
