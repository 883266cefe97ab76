"""The paper's figures: valid, non-trivial PNG files, from metrics of an offline run or their JSON."""
from __future__ import annotations

import json

import pytest

from gcs.cli.main import main
from gcs.record.plots import FIGURES, PlotError, write_figures
from gcs.scenarios.scenario import load_scenario
from gcs.offline.simulate import simulate

pytest.importorskip("matplotlib")
from matplotlib import image  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MIN_PNG_BYTES = 10_000


@pytest.fixture(scope="module")
def metrics() -> dict:
    return simulate(load_scenario("paper-three-continuous"), duration_s=60.0, model="point-mass").metrics


def _assert_figure(path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > MIN_PNG_BYTES, f"{path.name} is nearly empty"
    pixels = image.imread(path)
    assert pixels.shape[0] > 300 and pixels.shape[1] > 300
    assert pixels[..., :3].std() > 0.05, f"{path.name} is blank"


def test_every_figure_is_a_valid_png(metrics, tmp_path):
    written = write_figures(metrics, tmp_path / "figs")
    assert [p.name for p in written] == list(FIGURES)
    for path in written:
        _assert_figure(path)


def test_metrics_without_a_trajectory_are_refused(tmp_path):
    with pytest.raises(PlotError, match="not the metrics of a run"):
        write_figures({"scenario": "x"}, tmp_path)


def test_gcs_plot_draws_a_metrics_json(metrics, tmp_path, capsys):
    source = tmp_path / "run.json"
    source.write_text(json.dumps(metrics))
    assert main(["plot", str(source), "--out", str(tmp_path / "out")]) == 0
    assert len(capsys.readouterr().out.split()) == len(FIGURES)
    _assert_figure(tmp_path / "out" / "top_down.png")


def test_simulate_plot_writes_the_figures_a_single_vehicle_has(tmp_path):
    assert main(["simulate", "paper-case2", "--duration", "10", "--model", "point-mass",
                 "--plot", str(tmp_path)]) == 0
    _assert_figure(tmp_path / "trajectory_3d.png")
    assert not (tmp_path / "pair_distances.png").exists()  # no pair to draw


@pytest.mark.parametrize("name", ["run.json", "run.tlog"])
def test_a_missing_file_is_one_line_and_exit_2(name, capsys):
    assert main(["plot", f"/nonexistent/{name}", "--out", "/tmp/x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0] and f"/nonexistent/{name}" in err[0]
