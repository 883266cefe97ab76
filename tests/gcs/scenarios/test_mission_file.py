"""A scenario's target route from a mission file: QGroundControl .plan and MAVLink WPL 110."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gcs.formation.targets import WaypointTarget
from gcs.scenarios.mission_file import MissionFileError, mission_route_m
from gcs.scenarios.scenario import FleetOrigin, ScenarioError, load_scenario
from protocol.frames import GeoPoint, enu_to_geodetic

ORIGIN = FleetOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
GEO = GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
ROUTE_ENU_M = np.array([[0.0, 100.0, 20.0], [150.0, 100.0, 20.0], [150.0, -50.0, 30.0]])


def geodetic(enu_m) -> tuple[float, float, float]:
    lat, lon, alt = enu_to_geodetic(np.asarray(enu_m, float), GEO)
    return float(lat), float(lon), float(alt)


def plan_item(command: int, frame: int, lat: float, lon: float, alt: float) -> dict:
    return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": 1, "frame": frame,
            "params": [0, 0, 0, None, lat, lon, alt]}


def write_plan(path: Path, items: list[dict], home=(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)) -> Path:
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "hoverSpeed": 5,
                        "plannedHomePosition": list(home), "items": items}}
    path.write_text(json.dumps(plan), encoding="utf-8")
    return path


def relative_plan(path: Path) -> Path:
    """Takeoff, the three waypoints (altitudes relative to home), a DO_CHANGE_SPEED and RTL."""
    items = [plan_item(22, 3, 0, 0, 20)]
    for k, point in enumerate(ROUTE_ENU_M):
        lat, lon, _ = geodetic(point)
        items.append(plan_item(16, 3, lat, lon, point[2]))  # above home, which is the origin
        if k == 0:
            items.append({"type": "SimpleItem", "command": 178, "frame": 2, "params": [1, 3, -1, 0, 0, 0, 0]})
    items.append(plan_item(20, 2, 0, 0, 0))
    return write_plan(path, items)


def write_wpl(path: Path, rows: list[tuple[int, int, float, float, float]]) -> Path:
    """rows: (command, frame, lat, lon, alt), item 0 first (home)."""
    lines = ["QGC WPL 110"]
    for seq, (command, frame, lat, lon, alt) in enumerate(rows):
        lines.append(f"{seq}\t{int(seq == 0)}\t{frame}\t{command}\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.3f}\t1")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_plan_route_is_its_waypoints_in_the_fleet_frame(tmp_path):
    route = mission_route_m(relative_plan(tmp_path / "r.plan"), ORIGIN)
    # Takeoff, DO_CHANGE_SPEED and RTL carry no point; altitudes above home (= the origin) stay as they are.
    np.testing.assert_allclose(route, ROUTE_ENU_M, atol=0.02)


def test_plan_amsl_frame_and_a_home_elsewhere(tmp_path):
    lat, lon, _ = geodetic(ROUTE_ENU_M[0])
    lat2, lon2, _ = geodetic(ROUTE_ENU_M[1])
    items = [plan_item(16, 0, lat, lon, ORIGIN.alt_m + 20.0),  # AMSL
             plan_item(16, 3, lat2, lon2, 20.0)]  # above a home 5 m above the origin
    route = mission_route_m(write_plan(tmp_path / "a.plan", items,
                                       home=(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m + 5.0)), ORIGIN)
    np.testing.assert_allclose(route[:, 2], [20.0, 25.0], atol=0.02)


def test_wpl_route_uses_item_zero_as_home(tmp_path):
    home = geodetic([0.0, 0.0, 10.0])  # home 10 m above the origin, AMSL frame as MAVProxy writes it
    rows = [(16, 0, *home)]
    rows.append((22, 3, 0.0, 0.0, 15.0))
    rows += [(16, 3, *geodetic(p)[:2], p[2]) for p in ROUTE_ENU_M]
    route = mission_route_m(write_wpl(tmp_path / "r.waypoints", rows), ORIGIN)
    np.testing.assert_allclose(route[:, :2], ROUTE_ENU_M[:, :2], atol=0.02)
    np.testing.assert_allclose(route[:, 2], ROUTE_ENU_M[:, 2] + 10.0, atol=0.02)


def write_scenario(tmp_path: Path, tables: str, *, vehicles: str = "[[0, 0], [20, 0]]") -> Path:
    """A scenario at ORIGIN beside route.plan (and one.plan), its target (and traffic) tables ``tables``."""
    relative_plan(tmp_path / "route.plan")
    lat, lon, _ = geodetic(ROUTE_ENU_M[0])
    write_plan(tmp_path / "one.plan", [plan_item(16, 3, lat, lon, 20.0)])
    path = tmp_path / "s.toml"
    path.write_text(f"""\
description = "route"
duration_s = 100.0
z_d_m = 20.0
planar = true
leader = 0
initial_positions_m = {vehicles}

[origin]
lat_deg = {ORIGIN.lat_deg}
lon_deg = {ORIGIN.lon_deg}
alt_m = {ORIGIN.alt_m}

{tables}""", encoding="utf-8")
    return path


def test_scenario_target_from_a_plan_relative_to_the_scenario(tmp_path):
    write_scenario(tmp_path, """\
[target]
kind = "mission"
file = "route.plan"
speed_mps = 2.0
""")
    scenario = load_scenario(tmp_path / "s.toml")
    assert isinstance(scenario.target, WaypointTarget)
    assert scenario.target.speed_mps == 2.0
    np.testing.assert_allclose(scenario.target.position_m(0.0), ROUTE_ENU_M[0], atol=0.02)
    np.testing.assert_allclose(scenario.target.position_m(75.0), ROUTE_ENU_M[1], atol=0.05)  # 150 m at 2 m/s


def test_packaged_mission_scenario_flies_its_plan():
    scenario = load_scenario("mission-route")
    assert isinstance(scenario.target, WaypointTarget)
    assert scenario.target.points_m.shape == (4, 3)
    np.testing.assert_allclose(scenario.target.points_m[0], [220.0, 300.0, 10.0], atol=0.05)


def one_line(exc: pytest.ExceptionInfo) -> str:
    message = str(exc.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("content, words", [
    ("{not json", "invalid JSON"),
    ('{"mission": {}}', "no mission.items"),
    (json.dumps({"mission": {"items": [{"type": "ComplexItem", "complexItemType": "survey"}]}}),
     "survey items are not supported"),
    (json.dumps({"mission": {"items": [plan_item(16, 10, 47.4, 8.5, 20)]}}), "frame 10 is not supported"),
    (json.dumps({"mission": {"items": [plan_item(16, 3, 47.4, 8.5, 20)]}}), "no home position"),
    (json.dumps({"mission": {"items": [plan_item(16, 0, 97.4, 8.5, 20)]}}), "out of range"),
    (json.dumps({"mission": {"items": [plan_item(16, 0, None, 8.5, 20)]}}), "must be numbers"),
    (json.dumps({"mission": {"items": [plan_item(22, 3, 0, 0, 20)]}}), "no waypoint with a position"),
    (json.dumps({"mission": {"items": [plan_item(16, 0, 53.5, 10.0, 20)]}}), "km from the scenario's origin"),
])
def test_bad_plan_is_one_line_naming_the_file(tmp_path, content, words):
    path = tmp_path / "bad.plan"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(MissionFileError) as exc:
        mission_route_m(path, ORIGIN)
    assert words in one_line(exc) and str(path) in str(exc.value)


def test_bad_wpl_is_one_line(tmp_path):
    path = tmp_path / "bad.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t0\t16\tzero\n", encoding="utf-8")
    with pytest.raises(MissionFileError) as exc:
        mission_route_m(path, ORIGIN)
    assert "not a MAVLink waypoint file" in one_line(exc)


@pytest.mark.parametrize("target, words", [
    ('file = "missing.plan"\nspeed_mps = 1.0', "cannot read mission file"),
    ('file = "route.plan"', "'target.speed_mps' is required"),
    ('file = "one.plan"\nspeed_mps = 1.0', "at least 2 waypoints"),
])
def test_scenario_errors_name_the_target_field(tmp_path, target, words):
    write_scenario(tmp_path, f'[target]\nkind = "mission"\n{target}\n', vehicles="[[0, 0]]")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "s.toml")
    assert words in one_line(exc) and "s.toml" in str(exc.value)


def test_traffic_and_a_live_targets_script_may_fly_a_mission_route(tmp_path):
    write_scenario(tmp_path, """\
[target]
kind = "live"
source = "follow-target"

[target.script]
kind = "mission"
file = "route.plan"
speed_mps = 1.0

[[traffic]]
source = "adsb"
ident = 11259375

[traffic.script]
kind = "mission"
file = "route.plan"
speed_mps = 30.0
""", vehicles="[[0, 0]]")
    scenario = load_scenario(tmp_path / "s.toml")
    assert scenario.live_target is not None
    np.testing.assert_allclose(scenario.target.position_m(0.0), ROUTE_ENU_M[0], atol=0.02)
    np.testing.assert_allclose(scenario.traffic[0].script.position_m(5.0), ROUTE_ENU_M[1], atol=0.05)
