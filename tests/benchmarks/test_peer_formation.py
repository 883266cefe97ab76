"""benchmarks.peer_formation: homes, the comparison with the offline run, the properties kept, and one
flight on sitl-fleet vehicles (no firmware needed)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from benchmarks import peer_formation
from benchmarks.peer_formation import (FleetMix, FlightPlan, FlightRun, compare, deviation_from_offline_m,
                                       kept_properties, vehicle_homes)
from gcs.offline.simulate import simulate
from gcs.scenarios.scenario import load_scenario
from protocol.frames import GeoPoint, geodetic_to_enu

SCENARIO = load_scenario("paper-three-continuous")


@pytest.fixture(scope="module")
def offline() -> dict:
    return simulate(SCENARIO, duration_s=30.0).metrics


def _run(metrics: dict | None, returncode: int = 0, stderr: str = "") -> FlightRun:
    return FlightRun(metrics=metrics, returncode=returncode, stdout="", stderr=stderr, wall_time_s=1.0,
                     urls=("a", "b", "c"))


def test_the_homes_are_the_scenario_origin_plus_the_initial_points_on_the_ground() -> None:
    origin = GeoPoint(lat_deg=SCENARIO.origin.lat_deg, lon_deg=SCENARIO.origin.lon_deg, alt_m=SCENARIO.origin.alt_m)
    homes = vehicle_homes(SCENARIO)
    enu = np.array([geodetic_to_enu(h.lat_deg, h.lon_deg, h.alt_m, origin) for h in homes])
    expected = np.array(SCENARIO.initial_positions_m, float)
    expected[:, 2] = 0.0
    np.testing.assert_allclose(enu, expected, atol=0.01)


def test_the_mix_must_fill_the_scenario() -> None:
    with pytest.raises(ValueError, match="has 3 vehicles, the mix gives 2"):
        FlightPlan(scenario=SCENARIO, mix=FleetMix(arducopter=1, px4=1), duration_s=10.0)
    assert FleetMix(arducopter=1, px4=1, sitl=1).kinds() == ["arducopter", "px4", "sitl"]


def test_the_deviation_is_the_largest_distance_from_the_offline_position_at_the_same_time(offline) -> None:
    flight = copy.deepcopy(offline)
    # Vehicle 1 pushed 3 m east from t = 10 s on.
    for sample in flight["trajectory"]:
        if sample["t_s"] >= 10.0:
            sample["pos_m"][1][0] += 3.0
    deviation, at = deviation_from_offline_m(flight, offline)
    assert deviation[1] == pytest.approx(3.0, abs=1e-3)
    assert at[1] >= 10.0
    assert deviation[0] < 1e-3 and deviation[2] < 1e-3


def test_an_inactive_vehicle_does_not_count_while_it_is_out(offline) -> None:
    flight = copy.deepcopy(offline)
    for sample in flight["trajectory"]:
        if 5.0 <= sample["t_s"] <= 6.0:
            sample["pos_m"][2][1] += 50.0
            sample["active"][2] = False
    assert deviation_from_offline_m(flight, offline)[0][2] < 1e-3


def test_kept_properties_break_on_a_close_pair_an_obstacle_a_lost_or_released_vehicle_or_a_failed_run(offline) -> None:
    assert kept_properties(SCENARIO, _run(offline)).passed
    close = dict(offline, min_pair_distance_m=9.5)
    assert [c.name for c in kept_properties(SCENARIO, _run(close)).failed] == ["safety"]
    near = dict(offline, min_obstacle_distance_m=14.0)
    assert [c.name for c in kept_properties(SCENARIO, _run(near)).failed] == ["clearance"]
    lost = dict(offline, events=[{"t_s": 93.9, "event": "lost", "vehicle": 0, "system_id": 1}])
    verdict = kept_properties(SCENARIO, _run(lost))
    assert [c.name for c in verdict.failed] == ["vehicles"] and "vehicle 0 lost at 93.9 s" in verdict.failed[0].detail
    released = dict(offline, released={"vehicle 2": "left GUIDED"})
    assert [c.name for c in kept_properties(SCENARIO, _run(released)).failed] == ["vehicles"]
    failed = kept_properties(SCENARIO, _run(None, returncode=1, stderr="gcs run: error: arming refused"))
    assert [c.name for c in failed.failed] == ["gcs run"] and "arming refused" in failed.failed[0].detail


def test_a_sitl_fleet_flight_matches_the_offline_run_and_keeps_every_property(tmp_path) -> None:
    plan = FlightPlan(scenario=SCENARIO, mix=FleetMix(sitl=3), duration_s=20.0, speedup=4.0)
    run = peer_formation.fly(plan, work_dir=tmp_path)
    comparison = compare(plan, run, simulate(SCENARIO, duration_s=plan.duration_s).metrics)
    assert comparison.passed, [c.detail for c in comparison.kept.failed]
    # sitl-fleet flies the offline run's model: it takes off to z_d, the offline run starts there, and
    # a few cm are what the take-off leaves (the formation starts at the measured positions).
    assert comparison.deviation_m.max() < 0.5
    figures = {name: (a, b) for name, a, b, _ in comparison.figures}
    assert figures["closest pair"][0] == pytest.approx(figures["closest pair"][1], abs=0.5)


def test_the_cli_exits_non_zero_when_a_property_broke(monkeypatch, capsys, offline) -> None:
    broken = dict(offline, min_pair_distance_m=6.25)
    monkeypatch.setattr(peer_formation, "fly", lambda plan, work_dir: _run(broken))
    monkeypatch.setattr(peer_formation, "simulate", lambda scenario, duration_s: type("R", (), {"metrics": offline}))
    code = peer_formation.main(["--sitl", "3", "--duration", "30"])
    out, err = capsys.readouterr()
    assert code == 1 and "broke: safety" in err
    assert "closest pair 6.25 m vs 10 m" in out


def test_sitl_fleet_vehicles_run_in_one_process_alone_and_one_process_each_beside_real_ones() -> None:
    homes = vehicle_homes(SCENARIO)
    alone = FlightPlan(scenario=SCENARIO, mix=FleetMix(sitl=3), duration_s=10.0)
    ((options, count),) = peer_formation._sitl_processes(alone, homes, 201)
    assert count == 3 and options[:2] == ["--scenario", "paper-three-continuous"]
    beside = FlightPlan(scenario=SCENARIO, mix=FleetMix(arducopter=1, sitl=2), duration_s=10.0)
    processes = peer_formation._sitl_processes(beside, homes[1:], 201)
    assert [count for _, count in processes] == [1, 1]
    assert [options[options.index("--sysid-base") + 1] for options, _ in processes] == ["201", "202"]
    second = processes[1][0]
    assert second[second.index("--home") + 1] == f"{homes[2].lat_deg:.7f},{homes[2].lon_deg:.7f},{homes[2].alt_m:g}"
