"""One link, many vehicles: formations through one UDP port of ``sitl-fleet --shared-port``, mixed with
a link of its own, and through MAVProxy used as the router (several --master, one --out)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fleet_process import free_udp_base

SCENARIO = "paper-three-continuous"
SPEEDUP = "10"
DURATION_S = "20"
GCS_TIMEOUT_S = 150.0
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
REPO = Path(__file__).resolve().parents[2]


# A loaded two-core machine may leave the ground station a tick behind a sped-up fleet: that is the
# machine, not the link (tests/integration/test_spoofing.py allows the same).
LOAD_CHECKS = frozenset({"lag"})


def _flew(run, vehicles: list[int]) -> None:
    """The flight held every check of its verdict (but the machine's lag) with all ``vehicles``."""
    assert run.returncode in (0, 3), run.stderr[-2000:]
    metrics = run.metrics
    assert metrics is not None and set(metrics["verdict"]["failed"]) <= LOAD_CHECKS, run.stderr[-2000:]
    assert metrics["vehicles"] == len(vehicles) and metrics["released"] == {} and metrics["events"] == []


def test_a_formation_flies_through_one_shared_port_and_beside_a_link_of_its_own(sitl, gcs, tmp_path):
    port = free_udp_base(1)
    sitl("--scenario", SCENARIO, "--speedup", SPEEDUP, "--shared-port", str(port), count=3)
    run = gcs("run", SCENARIO, "--connect", f"udpout:127.0.0.1:{port}", "--duration", DURATION_S, "--no-dashboard",
              timeout_s=GCS_TIMEOUT_S)
    _flew(run, [1, 2, 3])
    assert run.metrics["drops"] == {f"udpout:127.0.0.1:{port}": {"foreign": 0, "implausible": 0}}

    # Vehicles 1 and 2 behind one port, vehicle 3 on its own: they fly in ascending system id, so
    # vehicle 3 is the scenario's third, whichever link is named first.
    port = free_udp_base(1)
    sitl("--scenario", SCENARIO, "--shard", "0/2", "--speedup", SPEEDUP, "--shared-port", str(port), count=2)
    single = sitl("--scenario", SCENARIO, "--shard", "1/2", "--sysid-base", "3", "--speedup", SPEEDUP, count=1)
    run = gcs("run", SCENARIO, "--connect", f"udpout:127.0.0.1:{single.base_port}", f"udpout:127.0.0.1:{port}",
              "--duration", DURATION_S, "--no-dashboard", timeout_s=GCS_TIMEOUT_S, metrics_name="mixed.json")
    _flew(run, [1, 2, 3])
    assert set(run.metrics["drops"]) == {f"udpout:127.0.0.1:{port}", f"udpout:127.0.0.1:{single.base_port}"}


def test_a_scenario_needing_more_vehicles_than_the_port_has_stops_naming_them(sitl, gcs):
    port = free_udp_base(1)
    sitl("--scenario", SCENARIO, "--shard", "0/2", "--speedup", SPEEDUP, "--shared-port", str(port), count=2)
    run = gcs("run", SCENARIO, "--connect", f"udpout:127.0.0.1:{port}", "--heartbeat-timeout", "3", "--no-dashboard",
              timeout_s=GCS_TIMEOUT_S)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines()[-1] == (
        f"gcs run: error: 3 vehicles share udpout:127.0.0.1:{port}, but 2 autopilots answered on it within 3 s "
        "(system 1, 2)")


@pytest.mark.slow
def test_a_formation_flies_through_mavproxy_as_the_router(sitl, gcs, processes, tmp_path):
    fleet = sitl("--scenario", SCENARIO, "--speedup", SPEEDUP, count=3)
    gcs_port = free_udp_base(1)
    env = {**os.environ, "HOME": str(tmp_path), "PYTHONPATH": str(REPO)}  # no user mavinit.scr
    masters = [f"--master=udpout:127.0.0.1:{fleet.base_port + i}" for i in range(3)]
    # --streamrate=-1: MAVProxy leaves the vehicles' stream rates to the ground station behind it.
    mavproxy = subprocess.Popen([sys.executable, str(MAVPROXY), *masters, f"--out=udpout:127.0.0.1:{gcs_port}",
                                 "--daemon", "--non-interactive", "--no-state", "--streamrate=-1"],
                                cwd=tmp_path, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    processes.append(mavproxy)
    run = gcs("run", SCENARIO, "--connect", f"udpin:127.0.0.1:{gcs_port}", "--duration", DURATION_S,
              "--no-dashboard", timeout_s=GCS_TIMEOUT_S)
    _flew(run, [1, 2, 3])
    # MAVProxy sends every vehicle's packets from its one --out socket: one address for three systems.
    assert run.metrics["drops"] == {f"udpin:127.0.0.1:{gcs_port}": {"foreign": 0, "implausible": 0}}
