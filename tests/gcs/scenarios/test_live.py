"""The live-world tables of a scenario: a live target, traffic, the environment settings."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.formation.targets import ConstantVelocityTarget, WaypointTarget
from gcs.scenarios.live import DEFAULT_TRAFFIC_RADIUS_M, LiveTarget
from gcs.scenarios.scenario import ScenarioError, load_scenario
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION

HEAD = """\
description = "live world"
duration_s = 100.0
z_d_m = 10.0
planar = true
leader = 0
initial_positions_m = [[0, 0], [20, 0]]
"""

LIVE_TARGET = """
[target]
kind = "live"
source = "follow-target"
silences_s = [[40.0, 60.0]]
[target.script]
kind = "waypoints"
points_m = [[0, 0, 10], [100, 0, 10]]
speed_mps = 2.0
"""

TRAFFIC = """
[[traffic]]
source = "adsb"
ident = 0xA1B2C3
callsign = "N123AB"
[traffic.script]
kind = "constant-velocity"
pos_m = [-300.0, 50.0, 10.0]
vel_mps = [8.0, 0.0, 0.0]

[[traffic]]
source = "global-position"
ident = 77
radius_m = 40.0
[traffic.script]
kind = "static"
pos_m = [60.0, 60.0, 10.0]
"""


def _load(tmp_path, text: str):
    path = tmp_path / "live.toml"
    path.write_text(HEAD + text, encoding="utf-8")
    return load_scenario(path)


def _error(tmp_path, text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        _load(tmp_path, text)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_a_live_target_flies_its_script_offline_and_says_where_it_comes_from(tmp_path):
    scenario = _load(tmp_path, LIVE_TARGET + TRAFFIC)
    assert scenario.live_target == LiveTarget(source=SOURCE_FOLLOW_TARGET, system_id=None, silences_s=((40.0, 60.0),))
    assert isinstance(scenario.target, WaypointTarget)
    np.testing.assert_allclose(scenario.target.position_m(10.0), [20.0, 0.0, 10.0])
    adsb, vehicle = scenario.traffic
    assert (adsb.source, adsb.ident, adsb.callsign, adsb.rate_hz) == (SOURCE_ADSB, 0xA1B2C3, "N123AB", 2.0)
    assert isinstance(adsb.script, ConstantVelocityTarget)
    assert (vehicle.source, vehicle.ident, vehicle.rate_hz) == (SOURCE_GLOBAL_POSITION, 77, 5.0)
    assert scenario.environment.radius_m(adsb) == DEFAULT_TRAFFIC_RADIUS_M
    assert scenario.environment.radius_m(vehicle) == 40.0


def test_a_scripted_scenario_has_no_live_world(tmp_path):
    scenario = _load(tmp_path, '[target]\nkind = "static"\npos_m = [1.0, 2.0, 10.0]\n')
    assert scenario.live_target is None and scenario.traffic == ()
    assert scenario.environment.vehicle_radius_m == scenario.field.r_beta_m  # the paper's obstacle radius


def test_environment_settings(tmp_path):
    scenario = _load(tmp_path, LIVE_TARGET + "\n[environment]\ntraffic_radius_m = 300.0\ntrack_timeout_s = 4.0\n")
    assert scenario.environment.traffic_radius_m == 300.0 and scenario.environment.track_timeout_s == 4.0


@pytest.mark.parametrize("old, new, words", [
    ('source = "follow-target"', 'source = "adsb"', "field 'target.source' must be one of follow-target"),
    ('source = "follow-target"', 'source = "global-position"', "field 'target.system_id' is required"),
    ('silences_s = [[40.0, 60.0]]', 'silences_s = [[60.0, 40.0]]', "field 'target.silences_s[0]'"),
    ('silences_s = [[40.0, 60.0]]', 'rate_hz = 0', "field 'target.rate_hz' must be positive"),
    ('silences_s = [[40.0, 60.0]]', 'system_id = 300', "field 'target.system_id' must be a MAVLink system id"),
    ('silences_s = [[40.0, 60.0]]', 'lost_afer_s = 3', "field 'target.lost_afer_s' is not a known setting"),
    ('[target.script]\nkind = "waypoints"', '[target.script]\nkind = "live"', "field 'target.script.kind'"),
])
def test_bad_live_target_is_one_line_naming_the_field(tmp_path, old, new, words):
    assert words in _error(tmp_path, LIVE_TARGET.replace(old, new))


@pytest.mark.parametrize("old, new, words", [
    ("ident = 0xA1B2C3", "ident = 0x1000000", "field 'traffic[0].ident' must be a 24-bit ICAO address"),
    ("ident = 77", "ident = 0", "field 'traffic[1].ident' must be a MAVLink system id"),
    ('callsign = "N123AB"', 'callsign = "TOOLONGSIGN"', "field 'traffic[0].callsign'"),
    ("radius_m = 40.0", "radius_m = -1.0", "field 'traffic[1].radius_m' must be positive"),
    ("ident = 77", "ident = 77\nspeed = 3", "field 'traffic[1].speed' is not a known setting"),
    ('[traffic.script]\nkind = "constant-velocity"', '[traffic.scrip]\nkind = "constant-velocity"',
     "field 'traffic[0].script' is required"),
])
def test_bad_traffic_is_one_line_naming_the_field(tmp_path, old, new, words):
    assert words in _error(tmp_path, LIVE_TARGET + TRAFFIC.replace(old, new, 1))


def test_two_tracks_with_one_identity_are_refused(tmp_path):
    text = LIVE_TARGET.replace('source = "follow-target"', 'source = "global-position"\nsystem_id = 77') + TRAFFIC
    assert "field 'traffic[1].ident' repeats target.system_id" in _error(tmp_path, text)
