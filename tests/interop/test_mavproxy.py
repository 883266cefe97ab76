"""MAVProxy, non-interactive, takes an ardupilot sitl-fleet vehicle to 10 m in GUIDED.

MAVProxy runs as a daemon with a module of its API (:mod:`tests.interop.mavproxy_guided_takeoff`)
typing ``mode guided``, ``arm throttle`` and ``takeoff 10``. The altitude is read on a link
of our own to the same port: the vehicle answers every peer on it.
"""
from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path

import pytest

from protocol.dialect import mavlink as M
from protocol.modes import copter_mode_number
from tests.fleet_process import GcsClient
from benchmarks.common import reap
from tests.interop.mavproxy_guided_takeoff import TAKEOFF_ALT_M

pytestmark = pytest.mark.slow

SPEEDUP = "5"
CLIMB_TIMEOUT_S = 60.0
REPO = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


def start_mavproxy(port: int, tmp_path: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "HOME": str(tmp_path), "PYTHONPATH": str(REPO)}  # no user mavinit.scr
    return subprocess.Popen([sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}",
                             "--load-module", "tests.interop.mavproxy_guided_takeoff",
                             "--daemon", "--non-interactive", "--no-state"],
                            cwd=tmp_path, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


async def watch_climb(port: int) -> tuple[float, int, bool]:
    """(height above home m, mode, armed) once the vehicle is within 0.3 m of TAKEOFF_ALT_M."""
    client = await GcsClient.connect(port, sysid=1)
    try:
        # ArduPilot streams nothing unasked; ask for our own position stream rather than wait for MAVProxy's.
        ack = await client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        position = await client.wait("GLOBAL_POSITION_INT", lambda m: m.relative_alt >= (TAKEOFF_ALT_M - 0.3) * 1000,
                                     timeout_s=CLIMB_TIMEOUT_S)
        beat = await client.wait("HEARTBEAT")
        return position.relative_alt / 1000, beat.custom_mode, bool(beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    finally:
        await client.close()


def test_mavproxy_takes_an_ardupilot_vehicle_to_ten_metres(sitl, processes, tmp_path):
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", "--speedup", SPEEDUP, count=1)
    mavproxy = start_mavproxy(fleet.base_port, tmp_path)
    processes.append(mavproxy)
    height_m, mode, armed = asyncio.run(watch_climb(fleet.base_port))
    reap(mavproxy)
    output = mavproxy.stdout.read() if mavproxy.stdout is not None else ""
    assert height_m == pytest.approx(TAKEOFF_ALT_M, abs=0.3)
    assert mode == copter_mode_number("GUIDED") and armed
    for line in ("DO_SET_MODE: ACCEPTED", "COMPONENT_ARM_DISARM: ACCEPTED", "NAV_TAKEOFF: ACCEPTED"):
        assert line in output, output
