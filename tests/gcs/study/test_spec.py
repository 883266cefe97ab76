"""Study files: the points a grid and random draws make, their keys, and one-line errors."""
from __future__ import annotations

from pathlib import Path

import pytest

from gcs.study.spec import StudyError, StudyPoint, load_study, point_scenario

GRID = """\
scenario = "paper-three"
duration_s = 60.0
[grid]
"field.k4" = [0.05, 0.2]
"target.speed_mps" = [0.18, 0.36, 0.72]
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_grid_is_every_combination_and_each_point_flies_its_values(tmp_path):
    spec = load_study(_write(tmp_path, GRID))
    assert spec.axes == ("field.k4", "target.speed_mps")
    assert [p.params for p in spec.points][:2] == [{"field.k4": 0.05, "target.speed_mps": 0.18},
                                                  {"field.k4": 0.05, "target.speed_mps": 0.36}]
    assert len(spec.points) == 6 and len({p.key for p in spec.points}) == 6
    assert spec.table == tmp_path / "study.csv" and spec.duration_s == 60.0 and spec.model == "point-mass"
    scenario = point_scenario(spec.base, spec.points[5])
    assert scenario.field.k4 == 0.2
    assert float((scenario.target.vel_mps ** 2).sum() ** 0.5) == pytest.approx(0.72)


def test_random_draws_repeat_for_a_seed_and_multiply_the_grid(tmp_path):
    text = GRID + '[random]\nsamples = 3\nseed = 7\n[random.axes]\n"field.k_lt" = { low = 0.5, high = 1.5 }\n' \
                  '"field.far_field" = { choices = ["printed", "continuous"] }\n'
    first, again = load_study(_write(tmp_path, text)), load_study(_write(tmp_path, text))
    assert len(first.points) == 18 and [p.params for p in first.points] == [p.params for p in again.points]
    draws = {p.params["field.k_lt"] for p in first.points}
    assert len(draws) == 3 and all(0.5 <= v <= 1.5 for v in draws)
    reseeded = load_study(_write(tmp_path, text.replace("seed = 7", "seed = 8")))
    assert {p.params["field.k_lt"] for p in reseeded.points} != draws


def test_a_fleet_size_axis_flies_a_jittered_swarm(tmp_path):
    spec = load_study(_write(tmp_path, 'scenario = "paper-seven-continuous"\n[grid]\n"fleet.size" = [3, 9]\n'
                                       '"fleet.seed" = [1, 2]\n'))
    sizes = [point_scenario(spec.base, p).vehicle_count for p in spec.points]
    assert sizes == [3, 3, 9, 9]
    a, b = (point_scenario(spec.base, p).initial_positions_m for p in spec.points[:2])
    assert not (a == b).all()  # another seed, another layout


def test_the_key_is_the_values_not_their_order():
    assert StudyPoint(params={"a": 1, "b": 2.5}).key == StudyPoint(params={"b": 2.5, "a": 1}).key
    assert StudyPoint(params={"a": 1}).key != StudyPoint(params={"a": 2}).key


@pytest.mark.parametrize("text, words", [
    ('duration_s = 60.0\n[grid]\n"field.k4" = [0.1]\n', "'scenario' (a packaged name or a path) is required"),
    ('scenario = "nope"\n[grid]\n"field.k4" = [0.1]\n', "scenario: unknown scenario 'nope'"),
    ('scenario = "paper-three"\n', "needs at least one axis"),
    ('scenario = "paper-three"\n[grid]\n"field.k44" = [0.1]\n', "unknown axis 'field.k44'"),
    ('scenario = "paper-three"\n[grid]\n"wind" = [0.1]\n', "unknown axis 'wind'"),
    ('scenario = "paper-three"\n[grid]\n"field.k4" = []\n', "must be a non-empty list"),
    ('scenario = "paper-three"\n[grid]\n"field.k4" = [-1.0]\n', "FieldParams.k4"),
    ('scenario = "paper-three"\n[grid]\n"field.k4" = [0.1, 0.1]\n', "two points have the same values"),
    ('scenario = "paper-three"\nmodel = "balloon"\n[grid]\n"field.k4" = [0.1]\n', "model must be one of"),
    ('scenario = "paper-three"\nduration = 5\n[grid]\n"field.k4" = [0.1]\n', "'duration' is not a known setting"),
    ('scenario = "paper-three"\n[grid]\n"fleet.seed" = [1, 2]\n', "'fleet.seed' needs 'fleet.size'"),
    ('scenario = "paper-case1"\n[grid]\n"target.speed_mps" = [0.5]\n', "needs a constant-velocity target"),
    ('scenario = "paper-three"\n[random]\nsamples = 0\n[random.axes]\n"field.k4" = { low = 0.1, high = 0.2 }\n',
     "samples must be a positive integer"),
    ('scenario = "paper-three"\n[random]\nsamples = 2\n[random.axes]\n"field.k4" = { low = 0.3, high = 0.2 }\n',
     "must be { low = A, high = B } with A < B"),
    ('scenario = "paper-three"\n[grid\n', "invalid TOML"),
])
def test_bad_study_files_are_one_line(tmp_path, text, words):
    with pytest.raises(StudyError) as info:
        load_study(_write(tmp_path, text))
    assert words in str(info.value) and "\n" not in str(info.value)
