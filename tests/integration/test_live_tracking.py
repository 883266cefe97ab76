"""The live world over MAVLink (issue 18): ``sitl-fleet`` and ``gcs run`` as subprocesses, a live
target and traffic sent by the test over real UDP sockets to ``gcs run --track-link``."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gcs.formation.targets import StaticTarget
from gcs.scenarios.scenario import load_scenario
from protocol.frames import GeoPoint
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET
from tests.fleet_process import GCS_RUN_TIMEOUT_S, free_udp_base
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
