"""The live world over MAVLink (issue 18): ``sitl-fleet`` and ``gcs run`` as subprocesses; a live
target and traffic sent by the test over real UDP sockets to ``gcs run --track-link``, or played by
``sitl-fleet`` from the packaged live scenarios, compared with ``gcs simulate``."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from gcs.cli.main import main
from gcs.formation.targets import StaticTarget
from gcs.scenarios.scenario import load_scenario
from protocol.frames import GeoPoint
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET
from benchmarks.common import reap
from tests.fleet_process import GCS_RUN_TIMEOUT_S, free_udp_base
from tests.integration.conftest import run_gcs, start_sitl
from tests.integration.track_sender import TrackSender

pytestmark = pytest.mark.slow  # loopback flights: tens of seconds each

SPEEDUP = 5.0
TARGET_SYSID = 201
ICAO = 0xA1B2C3
FINAL_TARGET_M = (35.0, 20.0, 10.0)
SCENARIO = f"""
description = "a live FOLLOW_TARGET that moves, turns and stops"
duration_s = 260.0
z_d_m = 10.0
planar = true
leader = 0
initial_positions_m = [[0.0, 0.0], [-20.0, 15.0], [-20.0, -15.0]]

[field]
far_field = "continuous"

[target]
kind = "live"
source = "follow-target"
system_id = {TARGET_SYSID}
[target.script]
kind = "waypoints"
points_m = [[5.0, 0.0, 10.0], [35.0, 0.0, 10.0], [{FINAL_TARGET_M[0]}, {FINAL_TARGET_M[1]}, 10.0]]
speed_mps = 1.0
"""
TAKEOFF_S = 30.0  # of the sender's clock: about when the formation starts (connect, arm, climb)
BAD_EVERY = 25  # every 25th FOLLOW_TARGET and ADSB_VEHICLE is spoiled, in turn: latitude, NaN, a jump


def _spoil(k, report):
    if k % BAD_EVERY or k == 0:
        return report
    kind = (k // BAD_EVERY) % 3
    if kind == 0:
        return dataclasses.replace(report, lat_deg=95.0)
    if kind == 1:
        return dataclasses.replace(report, alt_amsl_m=float("nan"), vel_ned_mps=(float("nan"), 0.0, 0.0)) \
            if report.source == SOURCE_FOLLOW_TARGET else dataclasses.replace(report, lon_deg=-190.0)
    return dataclasses.replace(report, lat_deg=report.lat_deg + 0.05)  # 5.6 km away: a jump


def test_live_target_is_tracked_and_bad_packets_are_dropped_and_counted(sitl, gcs, tmp_path: Path):
    path = tmp_path / "live-follow.toml"
    path.write_text(SCENARIO)
    scenario = load_scenario(path)
    origin = GeoPoint(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    fleet = sitl("--scenario", str(path), "--speedup", f"{SPEEDUP:g}", count=3)
    port = free_udp_base(1)
    target = TrackSender(port=port, source=SOURCE_FOLLOW_TARGET, ident=TARGET_SYSID, script=scenario.target,
                         origin=origin, rate_hz=5.0, speedup=SPEEDUP, spoil=_spoil, delay_s=TAKEOFF_S).start()
    # A light aircraft parked far outside every radius: its bad reports must change nothing.
    adsb = TrackSender(port=port, source=SOURCE_ADSB, ident=ICAO, script=StaticTarget(pos_m=np.array([2000.0, 0, 300])),
                       origin=origin, rate_hz=2.0, speedup=SPEEDUP, spoil=_spoil).start()
    try:
        flight = gcs("run", str(path), "--base-port", str(fleet.base_port), "--track-link",
                     f"udpin:127.0.0.1:{port}", "--no-dashboard", timeout_s=GCS_RUN_TIMEOUT_S)
    finally:
        target.stop()
        adsb.stop()
    assert flight.returncode == 0, (flight.stderr, flight.metrics and flight.metrics["lag"])
    m = flight.metrics
    live = m["live"]
    final = np.array(m["trajectory"][-1]["pos_m"][0])
    assert np.linalg.norm(final - FINAL_TARGET_M) < 1.0, (live, [(e["t_s"], e["pos_m"][0], e["target_m"])
                                                             for e in m["trajectory"][::20]])
    assert m["leader_target_distance_final_m"] < 1.0
    assert live["target"]["system_id"] == TARGET_SYSID
    assert live["tracks_started"] == 2 and live["tracks_timed_out"] == 0
    dropped = live["reports_dropped"]
    assert dropped["invalid"] >= 4 and dropped["jump"] >= 2
    assert live["closest_approach_m"][f"adsb:{ICAO}"] > 1500.0
    assert m["verdict"]["passed"], m["verdict"]


INTRUDER = "live-intruder-adsb"
INTRUDER_DURATION_S = 120.0  # the aircraft crosses the swarm's path about 50 s in
SILENT = "live-target-silent"  # its target is silent from 100 to 140 s
TURNS = "live-target-turns"  # its target walks at 1 m/s, turns and stops at 160 s
TURNS_DURATION_S = 320.0  # offline, the leader is within 1 m of the target's end from about 275 s on
SILENT_DURATION_S = 160.0
HOLD_FROM_S, HOLD_TO_S = 110.0, 137.0  # the loss starts at 103 s; by 110 s the leader has braked
# sitl-fleet starts its world up to 2 s before the formation starts (it waits for every vehicle at
# z_d, the ground station also for it to be at rest vertically): the silence comes that much earlier.
WORLD_LEAD_S = 2.5


@pytest.fixture(scope="module")
def intruder_runs(tmp_path_factory: pytest.TempPathFactory):
    """(MAVLink metrics, offline metrics) of the ADS-B intruder scenario, sitl-fleet playing the traffic."""
    tmp_path = tmp_path_factory.mktemp("intruder")
    started: list = []
    try:
        fleet = start_sitl(started, tmp_path, "--scenario", INTRUDER, "--speedup", f"{SPEEDUP:g}", count=3)
        flight = run_gcs(started, tmp_path, "run", INTRUDER, "--base-port", str(fleet.base_port), "--duration",
                         f"{INTRUDER_DURATION_S:g}", "--no-dashboard", "--tlog", str(tmp_path / "run.tlog"),
                         timeout_s=GCS_RUN_TIMEOUT_S, metrics_name="mavlink.json")
        assert flight.returncode == 0, (flight.stderr, flight.metrics and flight.metrics["lag"])
        offline = run_gcs(started, tmp_path, "simulate", INTRUDER, "--duration", f"{INTRUDER_DURATION_S:g}",
                          timeout_s=GCS_RUN_TIMEOUT_S, metrics_name="offline.json")
        assert offline.returncode == 0, offline.stderr
        yield flight.metrics, offline.metrics, tmp_path / "run.tlog"
    finally:
        for process in reversed(started):
            reap(process)


def test_an_intruder_crossing_keeps_its_clearance_and_the_swarm_its_distances(intruder_runs):
    m, _, _ = intruder_runs
    scenario = load_scenario(INTRUDER)
    key = f"adsb:{scenario.traffic[0].ident}"
    assert m["live"]["tracks_seen"] == 1 and m["live"]["tracks_timed_out"] == 0
    assert m["live"]["closest_approach_m"][key] >= scenario.min_obstacle_clearance_m
    assert m["min_obstacle_distance_m"] >= scenario.min_obstacle_clearance_m
    assert m["min_pair_distance_m"] >= scenario.safety_distance_m
    # Three vehicles forward each report: two of every three copies are duplicates, nothing worse.
    assert m["live"]["reports_dropped"]["invalid"] == m["live"]["reports_dropped"]["jump"] == 0
    assert m["live"]["reports_dropped"]["duplicate"] >= m["live"]["reports_accepted"]
    assert m["verdict"]["passed"], m["verdict"]


def test_the_intruder_offline_and_over_mavlink_agree(intruder_runs):
    # The closest approach, not the final positions: the damping term (10), (20) drags the swarm
    # along with the aircraft for some 300 m, so the final positions move with the second or two by
    # which sitl-fleet's world start (every vehicle within 0.2 m of z_d) precedes the formation's
    # (also at rest vertically).
    m, offline, _ = intruder_runs
    key = next(iter(offline["live"]["closest_approach_m"]))
    assert abs(m["live"]["closest_approach_m"][key] - offline["live"]["closest_approach_m"][key]) < 2.0


def test_a_silent_target_leaves_the_swarm_holding_with_its_distances_kept(sitl, gcs):
    fleet = sitl("--scenario", SILENT, "--speedup", f"{SPEEDUP:g}", count=3)
    flight = gcs("run", SILENT, "--base-port", str(fleet.base_port), "--duration", f"{SILENT_DURATION_S:g}",
                 "--no-dashboard", timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, (flight.stderr, flight.metrics and flight.metrics["lag"])
    m = flight.metrics
    [(lost_s, back_s)] = m["live"]["target"]["lost"]
    assert 103.0 - WORLD_LEAD_S <= lost_s <= 103.5 and 140.0 - WORLD_LEAD_S <= back_s <= 140.5, (lost_s, back_s)
    held = [np.array(e["pos_m"]) for e in m["trajectory"] if HOLD_FROM_S <= e["t_s"] < HOLD_TO_S]
    pairs = [(0, 1), (0, 2), (1, 2)]
    start = held[0]
    for pos in held:
        assert np.linalg.norm(pos[0] - start[0]) < 1.0
        for i, j in pairs:
            assert abs(np.linalg.norm(pos[i] - pos[j]) - np.linalg.norm(start[i] - start[j])) < 1.0
    after = [e for e in m["trajectory"] if e["t_s"] >= 155.0]
    assert np.linalg.norm(np.array(after[0]["pos_m"][0]) - start[0]) > 5.0  # it resumed the chase
    assert m["verdict"]["passed"], m["verdict"]


def test_the_intruder_flight_replays_to_its_tracks(intruder_runs, tmp_path: Path):
    m, _, tlog = intruder_runs
    out = tmp_path / "replayed.json"
    assert main(["replay", str(tlog), "--metrics-json", str(out)]) == 0
    replayed = json.loads(out.read_text())
    assert replayed["live"] == m["live"]
    assert replayed["min_obstacle_distance_m"] == pytest.approx(m["min_obstacle_distance_m"], rel=1e-12)
    assert [e.get("obstacles_m") for e in replayed["trajectory"]] == [e.get("obstacles_m") for e in m["trajectory"]]


def test_a_target_that_turns_and_stops_is_followed_as_offline(sitl, gcs):
    scenario = load_scenario(TURNS)
    final_target = scenario.target.position_m(TURNS_DURATION_S)
    # Lock-step: the longest of these flights, which a loaded machine would otherwise fail on lag.
    fleet = sitl("--scenario", TURNS, "--lockstep", count=3)
    flight = gcs("run", TURNS, "--base-port", str(fleet.base_port), "--duration", f"{TURNS_DURATION_S:g}",
                 "--no-dashboard", timeout_s=2 * GCS_RUN_TIMEOUT_S)  # as fast as the machine allows: 70-100 s
    assert flight.returncode == 0, (flight.stderr, flight.metrics and flight.metrics["lag"])
    offline = gcs("simulate", TURNS, "--duration", f"{TURNS_DURATION_S:g}", timeout_s=GCS_RUN_TIMEOUT_S,
                  metrics_name="offline.json")
    assert offline.returncode == 0, offline.stderr
    m = flight.metrics
    final = np.array(m["trajectory"][-1]["pos_m"])
    assert np.linalg.norm(final[0] - final_target) < 1.0
    assert m["live"]["target"]["lost"] == [] and m["live"]["tracks_started"] == 1
    assert m["live"]["target"]["first_heard_s"] < 1.0  # reports before the formation start are not used
    gap_m = np.linalg.norm(final - np.array(offline.metrics["trajectory"][-1]["pos_m"]), axis=1)
    assert gap_m.max() < 2.0, gap_m
