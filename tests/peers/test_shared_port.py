"""Real PX4 SIH instances flown through the one UDP port their GCS links share (14550), as
QGroundControl finds a PX4 multi-vehicle simulation: one ``--connect`` for the whole formation."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from benchmarks.common import reap
from benchmarks.peer_formation import vehicle_homes
from benchmarks.peers import port_free
from gcs.scenarios.scenario import load_scenario

SCENARIO = "paper-three-continuous"
GCS_PORT = 14550  # where every PX4 instance sends its GCS link (../shared/peers/README.md)
DURATION_S = "30"
GCS_TIMEOUT_S = 240.0
LOAD_CHECKS = frozenset({"lag"})  # a loaded machine may leave the ground station a tick behind


def test_three_px4_fly_a_formation_through_their_shared_gcs_port(px4, tmp_path) -> None:
    if not port_free("udp", GCS_PORT):
        pytest.skip(f"UDP {GCS_PORT} is taken (another ground station or test listens there)")
    peers = px4(3, homes=vehicle_homes(load_scenario(SCENARIO)), speed=1.0)
    path = tmp_path / "metrics.json"
    # --vehicles: the instances' system ids in scenario order (an instance's id is its number + 1).
    process = subprocess.Popen([sys.executable, "-m", "gcs", "run", SCENARIO, "--connect",
                                f"udpin:127.0.0.1:{GCS_PORT}", "--vehicles", ",".join(str(p.sysid) for p in peers),
                                "--duration", DURATION_S, "--no-dashboard", "--metrics-json", str(path)],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _, stderr = process.communicate(timeout=GCS_TIMEOUT_S)
    finally:
        reap(process)
    assert process.returncode in (0, 3), stderr[-2000:]
    metrics = json.loads(path.read_text())
    assert set(metrics["verdict"]["failed"]) <= LOAD_CHECKS, stderr[-2000:]
    assert metrics["vehicles"] == 3 and metrics["autopilots"] == ["PX4"] * 3
    assert metrics["released"] == {} and metrics["events"] == []
    assert list(metrics["drops"]) == [f"udpin:127.0.0.1:{GCS_PORT}"]  # one link carried the formation
