"""``gcs scenario grid``: a loadable file on stdout, bad settings in one line."""
from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli.main import main
from gcs.scenarios.scenario import load_scenario


def test_gcs_scenario_grid_writes_a_loadable_file(tmp_path: Path, capsys):
    assert main(["scenario", "grid", "--count", "7", "--spacing", "30", "--duration", "12"]) == 0
    path = tmp_path / "grid.toml"
    path.write_text(capsys.readouterr().out, encoding="utf-8")
    scenario = load_scenario(path)
    assert scenario.vehicle_count == 7 and scenario.duration_s == 12.0


@pytest.mark.parametrize("args", [["--count", "0"], ["--count", "5", "--spacing", "-1"],
                                  ["--count", "5", "--duration", "nan"]])
def test_gcs_scenario_grid_rejects_bad_settings_in_one_line(args, capsys):
    assert main(["scenario", "grid", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gcs scenario: error: grid:") and err.count("\n") == 1
