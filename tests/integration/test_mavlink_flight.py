"""Paper flights over MAVLink: a sitl-fleet subprocess, ``gcs run`` as a subprocess, loopback UDP.

The fleet runs at ``SPEEDUP`` times real time; the ground station runs on vehicle time, so
the flight is the one a real-time fleet would fly.
"""
from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from gcs.flight.demo import SitlFleetProcess
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink as M
from tests.fleet_process import GCS_RUN_TIMEOUT_S, GcsClient
from benchmarks.common import reap
from tests.integration.conftest import run_gcs, start_sitl

pytestmark = pytest.mark.slow  # loopback flights: tens of seconds each

SPEEDUP = "10"  # at 20 a loaded machine can starve the GCS past the 1 s offboard-loss failsafe
SWARM = "paper-three-continuous"
SWARM_DURATION_S = 300.0


def _final_positions(metrics: dict[str, Any]) -> np.ndarray:
    return np.array(metrics["trajectory"][-1]["pos_m"])


@pytest.fixture(scope="module")
def swarm_runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(MAVLink metrics, offline metrics) of the three-robot swarm over 300 s."""
    tmp_path = tmp_path_factory.mktemp("swarm")
    started: list[subprocess.Popen[Any]] = []
    try:
        sitl = start_sitl(started, tmp_path, "--scenario", SWARM, "--speedup", SPEEDUP, count=3)
        flight = run_gcs(started, tmp_path, "run", SWARM, "--base-port", str(sitl.base_port), "--duration",
                         f"{SWARM_DURATION_S:g}", "--no-dashboard", timeout_s=GCS_RUN_TIMEOUT_S,
                         metrics_name="mavlink.json")
        assert flight.returncode == 0, flight.stderr
        offline = run_gcs(started, tmp_path, "simulate", SWARM, "--model", "quadrotor", "--duration",
                          f"{SWARM_DURATION_S:g}", timeout_s=GCS_RUN_TIMEOUT_S, metrics_name="offline.json")
        assert offline.returncode == 0, offline.stderr
        assert flight.metrics is not None and offline.metrics is not None
        yield flight.metrics, offline.metrics
    finally:
        for process in reversed(started):
            reap(process)


def test_swarm_keeps_its_distances_over_mavlink(swarm_runs):
    mavlink_metrics, _ = swarm_runs
    scenario = load_scenario(SWARM)
    assert mavlink_metrics["sim_time_s"] == pytest.approx(SWARM_DURATION_S)
    assert mavlink_metrics["min_pair_distance_m"] >= scenario.safety_distance_m
    assert mavlink_metrics["min_obstacle_distance_m"] >= scenario.min_obstacle_clearance_m
    assert mavlink_metrics["max_altitude_error_m"] < 0.5
    assert mavlink_metrics["setpoints_sent"] == 3 * round(SWARM_DURATION_S * 20)
    assert mavlink_metrics["autopilots"] == ["PX4"] * 3


def test_offline_and_mavlink_flights_agree(swarm_runs):
    mavlink_metrics, offline_metrics = swarm_runs
    assert mavlink_metrics["trajectory"][-1]["t_s"] == offline_metrics["trajectory"][-1]["t_s"] == SWARM_DURATION_S
    gap_m = np.linalg.norm(_final_positions(mavlink_metrics) - _final_positions(offline_metrics), axis=1)
    assert gap_m.max() < 2.0, gap_m


def test_case1_leader_reaches_the_target_over_mavlink(sitl, gcs):
    fleet = sitl("--scenario", "paper-case1", "--speedup", SPEEDUP, count=1)
    flight = gcs("run", "paper-case1", "--base-port", str(fleet.base_port), "--duration", "400", "--no-dashboard",
                 timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    m = flight.metrics
    assert m["leader_target_distance_final_m"] < 1.0
    z_d = load_scenario("paper-case1").z_d_m
    settled = [e["pos_m"][0][2] for e in m["trajectory"] if e["t_s"] >= 60.0]
    assert max(abs(z - z_d) for z in settled) < 0.5
    assert m["max_altitude_error_m"] < 0.5


def test_ardupilot_fleet_flies_the_swarm(sitl, gcs):
    fleet = sitl("--scenario", SWARM, "--speedup", SPEEDUP, "--autopilot", "ardupilot", count=3)
    flight = gcs("run", SWARM, "--base-port", str(fleet.base_port), "--duration", "60", "--no-dashboard",
                 timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    assert flight.metrics["autopilots"] == ["ArduPilot"] * 3
    assert flight.metrics["min_pair_distance_m"] >= 10.0
    assert flight.metrics["max_altitude_error_m"] < 0.5


def test_a_vehicle_that_never_answers_is_named(sitl, gcs):
    fleet = sitl("--count", "2", "--speedup", SPEEDUP, count=3)  # the third port stays silent
    flight = gcs("run", SWARM, "--base-port", str(fleet.base_port), "--no-dashboard", "--heartbeat-timeout", "5",
                 timeout_s=60.0)
    assert flight.returncode == 1
    assert flight.stderr.strip() == (f"gcs run: error: no autopilot heartbeat on "
                                     f"udpout:127.0.0.1:{fleet.base_port + 2} after 5 s")
    assert flight.metrics is None


def test_interrupt_lands_every_vehicle(sitl, processes, tmp_path):
    fleet = sitl("--scenario", SWARM, "--speedup", SPEEDUP, count=3)
    metrics_path = tmp_path / "interrupted.json"
    process = subprocess.Popen([sys.executable, "-m", "gcs", "run", SWARM, "--base-port", str(fleet.base_port),
                                "--metrics-json", str(metrics_path)],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    processes.append(process)
    assert process.stdout is not None
    for line in process.stdout:  # status lines, twice a second
        if line.startswith("formation") and "t " in line:
            break
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60.0)
    assert process.returncode == 130, stderr
    assert "interrupted; vehicles landed" in stderr
    metrics = json.loads(metrics_path.read_text())
    assert 0.0 < metrics["sim_time_s"] < load_scenario(SWARM).duration_s

    async def disarmed() -> list[bool]:
        states = []
        for i in range(3):
            client = await GcsClient.connect(fleet.base_port + i, sysid=1 + i)
            try:
                beat = await client.wait("HEARTBEAT")
                states.append(not beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            finally:
                await client.close()
        return states

    assert asyncio.run(disarmed()) == [True, True, True]


def test_demo_starts_flies_and_stops_its_fleet(gcs):
    demo = gcs("demo", "--scenario", "paper-case1", "--duration", "20", "--speedup", SPEEDUP, "--no-dashboard",
               timeout_s=GCS_RUN_TIMEOUT_S)
    assert demo.returncode == 0, demo.stderr
    assert "1 vehicle(s) over MAVLink (PX4), 20.0 s of formation" in demo.stdout
    assert demo.metrics["sim_time_s"] == pytest.approx(20.0)


def test_sitl_fleet_process_is_stopped():
    async def body() -> tuple[bool, int | None]:
        fleet = await SitlFleetProcess.start("paper-case1", speedup=1.0, autopilot="px4", count=1)
        running = not fleet.exited
        await fleet.stop()
        return running, fleet.process.returncode

    running, code = asyncio.run(body())
    assert running and code is not None
