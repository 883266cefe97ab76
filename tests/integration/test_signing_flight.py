"""MAVLink 2 signing end to end: ``gcs run`` / ``gcs demo`` and ``sitl-fleet`` with ``--signing-key``."""
from __future__ import annotations

import hashlib

import pytest

from tests.fleet_process import GCS_RUN_TIMEOUT_S

SPEEDUP = "10"
PASSPHRASE = "formation test key"
KEY_HEX = hashlib.sha256(PASSPHRASE.encode()).hexdigest()  # the same key, as MAVProxy derives it


@pytest.mark.slow
def test_a_signed_gcs_run_flies_against_a_signed_fleet(sitl, gcs, tmp_path):
    key_file = tmp_path / "fleet.key"
    key_file.write_text(KEY_HEX + "\n")
    fleet = sitl("--scenario", "paper-case1", "--speedup", SPEEDUP, "--signing-key", str(key_file), count=1)
    flight = gcs("run", "paper-case1", "--base-port", str(fleet.base_port), "--duration", "20", "--no-dashboard",
                 "--signing-key", PASSPHRASE, timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    assert flight.metrics["sim_time_s"] == pytest.approx(20.0)
    assert flight.metrics["setpoints_sent"] == 20 * 20


@pytest.mark.slow
def test_a_gcs_with_the_wrong_key_names_the_signature_within_its_timeout(sitl, gcs):
    fleet = sitl("--count", "1", "--speedup", SPEEDUP, "--signing-key", KEY_HEX, count=1)
    flight = gcs("run", "paper-case1", "--base-port", str(fleet.base_port), "--no-dashboard", "--heartbeat-timeout",
                 "3", "--signing-key", "another key", timeout_s=30.0)
    assert flight.returncode == 1
    lines = flight.stderr.strip().splitlines()
    assert len(lines) == 1, flight.stderr
    assert lines[0].startswith(f"gcs run: error: no autopilot heartbeat on udpout:127.0.0.1:{fleet.base_port} "
                               "after 3 s; dropped ")
    assert lines[0].endswith(" packets signed with another key: is --signing-key the vehicle's?")
    assert flight.metrics is None


@pytest.mark.slow
def test_a_keyed_gcs_refuses_an_unsigned_fleet(sitl, gcs):
    fleet = sitl("--count", "1", "--speedup", SPEEDUP, count=1)
    flight = gcs("run", "paper-case1", "--base-port", str(fleet.base_port), "--no-dashboard", "--heartbeat-timeout",
                 "3", "--signing-key", KEY_HEX, timeout_s=30.0)
    assert flight.returncode == 1
    assert flight.stderr.strip().endswith("unsigned packets: does the vehicle sign (sitl-fleet --signing-key)?")


@pytest.mark.slow
def test_a_signed_demo_flies(gcs):
    demo = gcs("demo", "--scenario", "paper-case1", "--duration", "20", "--speedup", SPEEDUP, "--no-dashboard",
               "--signing-key", PASSPHRASE, timeout_s=GCS_RUN_TIMEOUT_S)
    assert demo.returncode == 0, demo.stderr
    assert demo.metrics["sim_time_s"] == pytest.approx(20.0)
