"""Scenario files: the packaged paper cases and one-line errors for bad files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.scenarios.scenario import Scenario, ScenarioError, list_scenarios, load_scenario
from gcs.formation.targets import ConstantVelocityTarget, StaticTarget, WaypointTarget

PACKAGED = ["paper-case1", "paper-case2", "paper-seven", "paper-seven-continuous", "paper-three",
            "paper-three-continuous"]

GOOD = """\
description = "test flight"
duration_s = 100.0
z_d_m = 10.0
planar = true
leader = 0
initial_positions_m = [[0, 0], [20, 0, 5]]

[field]
far_field = "linear"
k_lt = 0.7

[target]
kind = "constant-velocity"
pos_m = [50.0, 0.0, 10.0]
vel_mps = [0.3, -0.2, 0.0]

[[obstacles]]
pos_m = [25.0, 25.0, 10.0]
"""


def write(tmp_path: Path, text: str, name: str = "paper.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_every_packaged_scenario_loads():
    names = [name for name, _ in list_scenarios()]
    assert set(PACKAGED) <= set(names)  # the paper's cases, plus any documented variants
    assert names == sorted(names)
    for name, description in list_scenarios():
        scenario = load_scenario(name)
        assert isinstance(scenario, Scenario)
        assert scenario.name == name
        assert scenario.description == description and "\n" not in description
        assert scenario.initial_positions_m.shape == (scenario.vehicle_count, 3)
        assert 0 <= scenario.leader < scenario.vehicle_count
        assert scenario.z_d_m == 10.0
        if name.startswith(("paper-three", "paper-seven")):
            assert scenario.duration_s >= 1000.0
            assert scenario.planar
            assert scenario.safety_distance_m == 10.0
            assert scenario.min_obstacle_clearance_m == 15.0
            assert np.all(scenario.initial_positions_m[:, 2] == 0.0)  # on the ground
            assert scenario.field.far_field == ("continuous" if name.endswith("-continuous") else "printed")


def test_paper_case_readings():
    case1 = load_scenario("paper-case1")
    assert not case1.planar
    np.testing.assert_array_equal(case1.initial_positions_m, [[0, 0, 0]])
    assert isinstance(case1.target, StaticTarget)
    np.testing.assert_array_equal(case1.target.position_m(0.0), [30, 20, 10])

    case2 = load_scenario("paper-case2")
    assert case2.planar
    np.testing.assert_allclose(case2.target.position_m(10.0), [14.0, 11.0, 10.0])

    three = load_scenario("paper-three")
    np.testing.assert_array_equal(three.initial_positions_m[:, :2], [[30, 40], [20, 80], [50, 20]])
    np.testing.assert_array_equal(three.obstacles.position_m(0.0), [[100, 100, 10], [160, 160, 10]])
    np.testing.assert_allclose(three.target.position_m(100.0), [230.0, 280.0, 10.0])

    seven = load_scenario("paper-seven-continuous")
    assert seven.vehicle_count == 7  # leader + p1..p6; p7 is the leader listed twice
    np.testing.assert_array_equal(seven.initial_positions_m[seven.leader, :2], [30, 150])
    np.testing.assert_array_equal(seven.obstacles.position_m(0.0), [[130, 250, 10]])
    assert isinstance(seven.target, ConstantVelocityTarget)
    np.testing.assert_array_equal(seven.target.velocity_mps(0.0), [0.3, -0.2, 0.0])


def test_user_file_by_path(tmp_path):
    path = write(tmp_path, GOOD, "my-flight.toml")
    for arg in (path, str(path)):
        scenario = load_scenario(arg)
        assert scenario.name == "my-flight"
        assert scenario.source == str(path)
        np.testing.assert_array_equal(scenario.initial_positions_m, [[0, 0, 0], [20, 0, 5]])
        assert scenario.field.far_field == "linear"
        assert scenario.field.k_lt == 0.7
        assert scenario.field.k_vt == 0.8  # Table I where not given
        assert scenario.safety_distance_m == 10.0
        assert scenario.origin.lat_deg == pytest.approx(53.567)
        assert scenario.obstacles.count == 1


def test_waypoint_target(tmp_path):
    text = GOOD.replace('kind = "constant-velocity"\npos_m = [50.0, 0.0, 10.0]\nvel_mps = [0.3, -0.2, 0.0]',
                        'kind = "waypoints"\npoints_m = [[0, 0, 10], [100, 0, 10]]\nspeed_mps = 2.0')
    scenario = load_scenario(write(tmp_path, text))
    assert isinstance(scenario.target, WaypointTarget)
    np.testing.assert_allclose(scenario.target.position_m(10.0), [20, 0, 10])


def one_line_error(tmp_path, text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, text))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(tmp_path / "paper.toml") + ": ")
    return message


def test_mistyped_field_names_field_and_file(tmp_path):
    message = one_line_error(tmp_path, GOOD.replace("k_lt = 0.7", 'k_lt = "abc"'))
    assert message == f"{tmp_path / 'paper.toml'}: field 'field.k_lt' must be a number, got 'abc'"


@pytest.mark.parametrize(("old", "new", "field"), [
    ("duration_s = 100.0\n", "", "duration_s"),
    ('description = "test flight"\n', "", "description"),
    ('kind = "constant-velocity"\n', "", "target.kind"),
    ("vel_mps = [0.3, -0.2, 0.0]\n", "", "target.vel_mps"),
    ("[target]", "[targets]", "target"),
])
def test_missing_field(tmp_path, old, new, field):
    message = one_line_error(tmp_path, GOOD.replace(old, new))
    assert f"field '{field}'" in message
    assert "missing" in message or "not a known setting" in message


@pytest.mark.parametrize(("old", "new", "field"), [
    ("planar = true\n", "planar = true\ncolour = 'red'\n", "colour"),
    ("k_lt = 0.7\n", "k_lt = 0.7\nk_xx = 1.0\n", "field.k_xx"),
    ("pos_m = [25.0, 25.0, 10.0]\n", "pos_m = [25.0, 25.0, 10.0]\nradius_m = 3\n", "obstacles[0].radius_m"),
])
def test_unknown_field(tmp_path, old, new, field):
    message = one_line_error(tmp_path, GOOD.replace(old, new))
    assert f"field '{field}' is not a known setting" in message


@pytest.mark.parametrize(("old", "new", "field"), [
    ("planar = true", "planar = 1", "planar"),
    ("leader = 0", "leader = 0.5", "leader"),
    ("leader = 0", "leader = 2", "leader"),
    ("duration_s = 100.0", "duration_s = -1.0", "duration_s"),
    ("duration_s = 100.0", "duration_s = true", "duration_s"),
    ("initial_positions_m = [[0, 0], [20, 0, 5]]", "initial_positions_m = [[0, 0], [20]]",
     "initial_positions_m[1]"),
    ("initial_positions_m = [[0, 0], [20, 0, 5]]", "initial_positions_m = []", "initial_positions_m"),
    ("pos_m = [50.0, 0.0, 10.0]", "pos_m = [50.0, 0.0]", "target.pos_m"),
    ('kind = "constant-velocity"', 'kind = "spiral"', "target.kind"),
    ('far_field = "linear"', 'far_field = "quadratic"', "field.far_field"),
    ("k_lt = 0.7", "k_lt = -0.7", "field.k_lt"),
    ("k_lt = 0.7", "r0_alpha_m = 40.0", "field.r0_alpha_m"),
])
def test_bad_value(tmp_path, old, new, field):
    assert old in GOOD
    message = one_line_error(tmp_path, GOOD.replace(old, new))
    assert f"field '{field}'" in message


def test_invalid_toml_is_one_line(tmp_path):
    message = one_line_error(tmp_path, GOOD + "\n[field\n")
    assert "invalid TOML" in message


def test_unknown_name_lists_packaged():
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-nine")
    message = str(info.value)
    assert "paper-nine" in message and "\n" not in message
    for name in PACKAGED:
        assert name in message


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "absent.toml")
