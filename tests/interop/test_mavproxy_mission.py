"""MAVProxy, non-interactive, loads a waypoint file and a fence file into an ardupilot sitl-fleet vehicle
(``wp load``, ``fence load``), takes off, flies the mission in AUTO to its RTL and lists it
(``wp list``). MAVProxy types through :mod:`tests.interop.mavproxy_mission`; the flight is
watched on a link of our own to the same port."""
from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.common import reap
from protocol.dialect import mavlink as M
from tests.fleet_process import GcsClient
from tests.interop.mavproxy_mission import FENCE_FILE, LAST_SEQ, MISSION_FILE
from tests.interop.test_mavproxy import MAVPROXY, REPO
from tests.interop.test_mission_protocol import HOME_LAT_DEG, HOME_LON_DEG

pytestmark = pytest.mark.slow

FLIGHT_TIMEOUT_S = 120.0
LIST_WAIT_S = 3.0
SPEEDUP = "2"  # MAVProxy's heartbeat is 1 Hz of wall time: FS_GCS_TIMEOUT (5 s) must stay above 1 s of it
STEP_DEG = 3e-4  # about 33 m north


def write_files(folder: Path) -> None:
    """A QGC WPL 110 mission (home, takeoff, two waypoints, RTL) and fence (an inclusion circle)."""
    rows = [(0, 1, 0, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_DEG, HOME_LON_DEG, 0.0),
            (1, 0, 3, M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 10.0),
            (2, 0, 3, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_DEG + STEP_DEG, HOME_LON_DEG, 10.0),
            (3, 0, 3, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_DEG + STEP_DEG, HOME_LON_DEG + STEP_DEG, 10.0),
            (4, 0, 3, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0)]
    lines = ["QGC WPL 110"] + [f"{seq}\t{current}\t{frame}\t{command}\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t{alt:g}\t1"
                               for seq, current, frame, command, lat, lon, alt in rows]
    (folder / MISSION_FILE).write_text("\n".join(lines) + "\n")
    fence = f"0\t0\t0\t{M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION}\t300\t0\t0\t0\t{HOME_LAT_DEG:.7f}\t{HOME_LON_DEG:.7f}\t0\t1"
    (folder / FENCE_FILE).write_text("QGC WPL 110\n" + fence + "\n")


async def watch(port: int) -> tuple[list[int], bool]:
    """The MISSION_ITEM_REACHED sequence up to the last item, and whether the vehicle then disarmed."""
    client = await GcsClient.connect(port, sysid=1)
    reached: list[int] = []
    try:
        while not reached or reached[-1] != LAST_SEQ:
            msg = await client.wait("MISSION_ITEM_REACHED", timeout_s=FLIGHT_TIMEOUT_S)
            if not reached or reached[-1] != msg.seq:
                reached.append(msg.seq)
        beat = await client.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED,
                                 timeout_s=FLIGHT_TIMEOUT_S)
        await asyncio.sleep(LIST_WAIT_S)  # MAVProxy's ``wp list`` download, typed at the last item
        return reached, beat is not None
    finally:
        await client.close()


def test_mavproxy_loads_a_mission_and_a_fence_flies_it_in_auto_and_lists_it(sitl, processes, tmp_path):
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", "--speedup", SPEEDUP, count=1)
    write_files(tmp_path)
    env = {**os.environ, "HOME": str(tmp_path), "PYTHONPATH": str(REPO)}  # no user mavinit.scr
    mavproxy = subprocess.Popen([sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{fleet.base_port}",
                                 "--load-module", "tests.interop.mavproxy_mission", "--daemon", "--non-interactive",
                                 "--no-state"], cwd=tmp_path, env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    processes.append(mavproxy)
    reached, disarmed = asyncio.run(watch(fleet.base_port))
    reap(mavproxy)
    output = mavproxy.stdout.read() if mavproxy.stdout is not None else ""
    assert reached == [1, 2, 3, 4], output  # item 0 is home; the RTL item lands it
    assert disarmed
    for line in ("Sent all 5 waypoints", "Got MISSION_ACK: TYPE_MISSION: ACCEPTED", "Sent all 1 fence items",
                 "Got MISSION_ACK: TYPE_FENCE: ACCEPTED", "Requesting 5 waypoints"):
        assert line in output, output
    listed = [line.split()[:2] for line in output.splitlines() if line.startswith(("16 ", "20 ", "22 "))]
    assert listed == [["16", "0"], ["22", "3"], ["16", "3"], ["16", "3"], ["20", "3"]], output  # wp list: as loaded
