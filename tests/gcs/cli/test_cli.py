"""The gcs command line: subcommands, exit codes, one-line errors."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from gcs.cli.main import main
from gcs.scenarios.scenario import list_scenarios


def test_scenarios_lists_names_and_descriptions(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "paper-seven-continuous" in out
    assert "7-robot swarm" in out
    assert len(out.splitlines()) == len(list_scenarios())


def test_simulate_writes_metrics(tmp_path, capsys):
    path = tmp_path / "m.json"
    code = main(["simulate", "paper-case2", "--duration", "5", "--model", "point-mass",
                 "--metrics-json", str(path), "--rate-hz", "10"])
    assert code == 0
    metrics = json.loads(path.read_text())
    assert metrics["scenario"] == "paper-case2"
    assert metrics["sim_time_s"] == pytest.approx(5.0)
    assert metrics["setpoints_sent"] == 50
    assert "leader-target distance" in capsys.readouterr().out


def test_simulate_flies_the_papers_position_only_form(tmp_path):
    path = tmp_path / "m.json"
    assert main(["simulate", "paper-case2", "--duration", "20", "--setpoints", "position",
                 "--metrics-json", str(path)]) == 0
    metrics = json.loads(path.read_text())
    assert metrics["setpoints"] == "position" and metrics["model"] == "quadrotor"
    assert metrics["leader_setpoint_lag_m"] > 0.1  # the regulator trails the leader's moving reference


@pytest.mark.parametrize("argv", [
    ["simulate", "paper-nine"],
    ["simulate", "paper-case1", "--duration", "-1"],
    ["simulate", "paper-case1", "--duration", "soon"],
    ["simulate", "paper-case1", "--model", "glider"],
    ["simulate", "paper-case1", "--setpoints", "velocity"],
    ["run", "paper-case1", "--setpoints", "velocity"],
    ["simulate", "/nonexistent/x.toml"],
    ["fly"],
    [],
])
def test_bad_input_exits_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as info:
        raise SystemExit(main(argv))
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.strip().splitlines()) == 1
    assert "error" in captured.err


def test_python_dash_m_gcs():
    result = subprocess.run([sys.executable, "-m", "gcs", "scenarios"], capture_output=True, text=True,
                            check=False, timeout=60)
    assert result.returncode == 0
    assert "paper-case1" in result.stdout


def test_a_broken_property_exits_3_naming_it(tmp_path, capsys):
    """Closest pair 19.7 m against a safety distance of 25 m: the run completes, its verdict fails."""
    from importlib import resources

    packaged = resources.files("gcs.scenarios") / "paper-three-continuous.toml"
    text = packaged.read_text(encoding="utf-8").replace("safety_distance_m = 10.0", "safety_distance_m = 25.0")
    scenario = tmp_path / "tight.toml"
    scenario.write_text(text)
    path = tmp_path / "m.json"
    code = main(["simulate", str(scenario), "--duration", "60", "--model", "point-mass", "--metrics-json", str(path)])
    assert code == 3
    out, err = capsys.readouterr()
    assert "2 of 3 checks held" in out
    err = err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gcs simulate: error: the flight broke safety_distance (closest pair")
    verdict = json.loads(path.read_text())["verdict"]
    assert verdict["passed"] is False and verdict["failed"] == ["safety_distance"]
    assert verdict["checks"]["safety_distance"]["limit"] == 25.0
    assert verdict["checks"]["flew_to_end"]["passed"] is True
