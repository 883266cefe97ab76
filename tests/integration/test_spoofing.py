"""Spoofed packets during a loopback flight (issue 20): sitl-fleet and ``gcs run`` as subprocesses,
and a hostile neighbour on another local address sending valid MAVLink 2 frames that claim to be
vehicle 1 (the leader): HEARTBEATs saying it disarmed or changed mode or is another autopilot,
positions a billion metres out, a flipped attitude, stray COMMAND_ACKs.

- On ``udpout`` links (one socket per vehicle, connected) the kernel drops them all: the flight's
  metrics are an undisturbed flight's, and the kernel's count of datagrams nobody took grew by at
  least as many as were sent.
- On one shared ``udpin`` link hearing the whole fleet (``sitl-fleet --out``), the ground station
  drops and counts them itself: the same flight, ``drops`` in the metrics.
- A vehicle whose pilot really switches it out of OFFBOARD mid-flight is still released.
"""
from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from benchmarks.common import reap
from gcs.cli.output import EXIT_PROPERTY
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink as M
from protocol.link import open_link
from protocol.modes import px4_base_mode, px4_custom_mode, px4_do_set_mode_params
from tests.fleet_process import free_udp_base

pytestmark = pytest.mark.slow  # loopback flights: tens of seconds each

SCENARIO = "paper-three-continuous"
SPEEDUP = "10"
DURATION_S = "150"
GCS_TIMEOUT_S = 150.0
SPOOF_HOST = "127.0.0.2"  # another local address: all of 127/8 is loopback on Linux
SPOOF_RATE_HZ = 2000.0
# Run-to-run spread of undisturbed flights of SCENARIO at 10x for DURATION_S (the ticks meet the
# telemetry at other instants each run), measured on a loaded two-core machine over five flights on
# udpout and shared udpin links: closest pair 17.69-19.70 m, leader-target at the end 236.9-238.9 m.
# The flood of the issue moved the leader-target distance by 35 m and handed the lead on.
SPREAD_PAIR_M = 3.0
SPREAD_LEADER_TARGET_M = 4.0
# Verdict checks the load of a busy machine decides, not a flood: an undisturbed flight here broke
# "lag" (31 of 100 ticks late at 10x). Every other check must hold.
LOAD_CHECKS = frozenset({"lag"})


def _spoofed_frames() -> list[bytes]:
    """Valid MAVLink 2 frames from "system 1, component 1" that would each mislead a credulous ground station."""
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    quad, px4 = M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4
    loiter = px4_custom_mode("AUTO.LOITER")
    messages = [
        M.MAVLink_heartbeat_message(quad, px4, 0, 0, M.MAV_STATE_STANDBY, 3),  # "disarmed"
        M.MAVLink_heartbeat_message(quad, px4, px4_base_mode("AUTO.LOITER", armed=True), loiter,
                                    M.MAV_STATE_ACTIVE, 3),  # "the pilot took it"
        M.MAVLink_heartbeat_message(quad, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, M.MAV_STATE_STANDBY, 3),
        M.MAVLink_local_position_ned_message(4_000_000, 1e9, -1e9, -10.0, 0.0, 0.0, 0.0),
        M.MAVLink_attitude_message(4_000_000, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        M.MAVLink_command_ack_message(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED),
        M.MAVLink_command_ack_message(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED),
    ]
    frames = []
    for msg in messages:
        frames.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) & 0xFF
    return frames


class Flood(threading.Thread):
    """Sends the spoofed frames in turn from ``SPOOF_HOST`` at ``SPOOF_RATE_HZ`` to the addresses
    ``targets()`` names (asked every :data:`RETARGET_S`), from ``delay_s`` after it first names one
    until :meth:`stop`; counts what it sent."""

    RETARGET_S = 0.25

    def __init__(self, targets: Callable[[], list[tuple[str, int]]], *, delay_s: float = 0.0) -> None:
        super().__init__(daemon=True)
        self.targets = targets
        self.delay_s = delay_s
        self.sent = 0
        self._halt = threading.Event()

    def run(self) -> None:
        frames = _spoofed_frames()
        while not (addresses := self.targets()):
            if self._halt.wait(self.RETARGET_S):
                return
        if self._halt.wait(self.delay_s):
            return
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind((SPOOF_HOST, 0))
            next_s = retarget_s = time.monotonic()
            while not self._halt.is_set():
                if time.monotonic() >= retarget_s:
                    addresses = self.targets() or addresses
                    retarget_s = time.monotonic() + self.RETARGET_S
                for address in addresses:
                    try:
                        sock.sendto(frames[self.sent % len(frames)], address)
                        self.sent += 1
                    except OSError:  # an ICMP port-unreachable reported back: the flood goes on
                        pass
                next_s += 1.0 / SPOOF_RATE_HZ
                delay = next_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)

    def stop(self) -> None:
        self._halt.set()
        self.join(5.0)


def _udp_sockets(pid: int) -> list[tuple[int, bool]]:
    """(local port, connected) of every UDP socket of process ``pid`` (gone: none)."""
    inodes = set()
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return []
    for fd in fds:
        try:
            target = fd.readlink().name
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    sockets = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        local, remote, inode = fields[1], fields[2], fields[9]
        if inode in inodes:
            sockets.append((int(local.split(":")[1], 16), not remote.endswith(":0000")))
    return sockets


def _udpout_sockets(pid: int) -> list[tuple[str, int]]:
    """The local addresses of the connected UDP sockets of ``pid``: a ground station's udpout links."""
    return [("127.0.0.1", port) for port, connected in _udp_sockets(pid) if connected]


def _udp_no_ports() -> int:
    """The kernel's count of UDP datagrams that reached no socket (``/proc/net/snmp``, Udp NoPorts)."""
    header, values = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines() if line.startswith("Udp:")][:2]
    return int(values[header.index("NoPorts")])


def _fly(processes: list[subprocess.Popen[Any]], tmp_path: Path, name: str, *args: str,
         during: Callable[[subprocess.Popen[str]], Callable[[], None]] | None = None,
         may_fail: frozenset[str] = LOAD_CHECKS) -> dict[str, Any]:
    """``gcs run SCENARIO ARGS`` to completion, its verdict failing none but the checks ``may_fail``;
    ``during(process)`` starts something beside it and returns how to stop it. Returns the metrics,
    with its stderr."""
    path = tmp_path / f"{name}.json"
    argv = [sys.executable, "-m", "gcs", "run", SCENARIO, "--duration", DURATION_S, "--no-dashboard",
            "--metrics-json", str(path), *args]
    process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    processes.append(process)
    stop = during(process) if during is not None else None
    try:
        _, stderr = process.communicate(timeout=GCS_TIMEOUT_S)
    finally:
        if stop is not None:
            stop()
    assert process.returncode in (0, EXIT_PROPERTY), stderr
    metrics = json.loads(path.read_text())
    assert set(metrics["verdict"]["failed"]) <= may_fail, stderr[-2000:]
    assert (process.returncode == 0) == metrics["verdict"]["passed"]
    metrics["stderr"] = stderr
    return metrics


def _assert_undisturbed(flown: dict[str, Any], baseline: dict[str, Any], safety_distance_m: float) -> None:
    print(f"{flown['links'][0]}: closest pair {flown['min_pair_distance_m']:.2f} m (undisturbed "
          f"{baseline['min_pair_distance_m']:.2f} m), leader-target at the end "
          f"{flown['leader_target_distance_final_m']:.2f} m ({baseline['leader_target_distance_final_m']:.2f} m), "
          f"drops {flown['drops']}")
    assert flown["released"] == {} and flown["events"] == [], flown["stderr"][-2000:]
    assert flown["leader_final"] == 0
    assert flown["min_pair_distance_m"] >= safety_distance_m
    assert abs(flown["min_pair_distance_m"] - baseline["min_pair_distance_m"]) <= SPREAD_PAIR_M
    assert abs(flown["leader_target_distance_final_m"] - baseline["leader_target_distance_final_m"]) <= SPREAD_LEADER_TARGET_M


def _beside(flood: Flood, pid: list[int]) -> Callable[[subprocess.Popen[str]], Callable[[], None]]:
    """What :func:`_fly` starts beside the ground station: ``flood`` (``pid`` gets the ground station's)."""
    def start(process: subprocess.Popen[str]) -> Callable[[], None]:
        pid.append(process.pid)
        flood.start()
        return flood.stop
    return start


def test_floods_of_spoofed_packets_change_nothing_on_udpout_or_on_a_shared_udpin_link(sitl, processes, tmp_path):
    safety_m = load_scenario(SCENARIO).safety_distance_m
    fleet = sitl("--scenario", SCENARIO, "--speedup", SPEEDUP, count=3)
    baseline = _fly(processes, tmp_path, "baseline", "--base-port", str(fleet.base_port))
    reap(fleet.process)

    # udpout: the flood goes to the ground station's own sockets, found as it opens them.
    fleet = sitl("--scenario", SCENARIO, "--speedup", SPEEDUP, count=3)
    gcs_pid: list[int] = []
    flood = Flood(lambda: _udpout_sockets(gcs_pid[0]))
    no_ports = _udp_no_ports()
    flown = _fly(processes, tmp_path, "udpout", "--base-port", str(fleet.base_port), during=_beside(flood, gcs_pid))
    reap(fleet.process)
    print(f"udpout: {flood.sent} spoofed frames sent, kernel NoPorts +{_udp_no_ports() - no_ports}")
    assert flood.sent > 20_000
    assert _udp_no_ports() - no_ports >= flood.sent  # the kernel took every one of them
    _assert_undisturbed(flown, baseline, safety_m)
    assert all(d == {"foreign": 0, "implausible": 0} for d in flown["drops"].values())

    # One udpin link for the whole fleet, which streams to it (--out). The flood starts 2.5 s after
    # the ground station has its socket: by then it has heard every vehicle and assigned them (it
    # listens a second after it heard enough, fleet.ASSIGN_SETTLE_S; binding is to the first sender
    # heard, and a second sender with the same ids before the assignment would stop the start).
    port = free_udp_base(1)
    fleet = sitl("--scenario", SCENARIO, "--speedup", SPEEDUP, "--out", f"udp:127.0.0.1:{port}", count=3)
    url = f"udpin:127.0.0.1:{port}"
    gcs_pid = []
    flood = Flood(lambda: [("127.0.0.1", port)] if any(p == port for p, _ in _udp_sockets(gcs_pid[0])) else [],
                  delay_s=2.5)
    flown = _fly(processes, tmp_path, "shared", *[arg for _ in range(3) for arg in ("--connect", url)],
                 during=_beside(flood, gcs_pid))
    print(f"shared udpin: {flood.sent} spoofed frames sent")
    _assert_undisturbed(flown, baseline, safety_m)
    drops = flown["drops"][url]
    # Counted while the ground station still read its link (the flood goes on until it has exited).
    assert 20_000 < drops["foreign"] <= flood.sent
    assert drops["implausible"] == 0
    assert "frames from a sender using a bound (system, component) id from another address" in flown["stderr"]
    assert flown["stderr"].count("from another address") < 20  # told once in a while, never per packet


def test_a_vehicle_its_pilot_takes_is_released_despite_the_flood(sitl, processes, tmp_path):
    fleet = sitl("--scenario", SCENARIO, "--speedup", SPEEDUP, count=3)
    gcs_pid: list[int] = []
    flood = Flood(lambda: _udpout_sockets(gcs_pid[0]))
    pilot_done = threading.Event()
    pilot_errors: list[BaseException] = []
    pilot = threading.Thread(target=_pilot_takes_vehicle_2, args=(fleet.base_port + 1, pilot_done, pilot_errors),
                             daemon=True)

    def start(process: subprocess.Popen[str]) -> Callable[[], None]:
        stop_flood = _beside(flood, gcs_pid)(process)
        pilot.start()

        def stop() -> None:
            stop_flood()
            pilot_done.set()
            pilot.join(10.0)
        return stop

    flown = _fly(processes, tmp_path, "pilot", "--base-port", str(fleet.base_port), during=start,
                 may_fail=LOAD_CHECKS | {"none_released", "flew_to_end"})  # released: out of the formation
    assert not pilot_errors, pilot_errors
    name = f"udpout:127.0.0.1:{fleet.base_port + 1} (system 2)"
    assert flown["released"] == {name: "left OFFBOARD (now AUTO.LOITER)"}, flown["stderr"][-2000:]
    assert "none_released" in flown["verdict"]["failed"]
    assert flown["trajectory"][-1]["active"] == [True, False, True]  # the other two flew on
    assert flood.sent > 10_000


def _pilot_takes_vehicle_2(port: int, done: threading.Event, errors: list[BaseException]) -> None:
    """A second ground station (system 254) on vehicle 2's port: once it flies OFFBOARD at altitude for
    a while, switch it to AUTO.LOITER, as a pilot's RC switch would."""

    async def body() -> None:
        state: dict[str, Any] = {}

        def record(msg: M.MAVLink_message) -> None:
            if msg.get_srcSystem() == 2 and msg.get_type() in ("HEARTBEAT", "LOCAL_POSITION_NED"):
                state[msg.get_type()] = msg

        link = await open_link(f"udpout:127.0.0.1:{port}", source_system=254,
                               source_component=M.MAV_COMP_ID_MISSIONPLANNER, on_message=record)
        try:
            offboard = px4_custom_mode("OFFBOARD")
            airborne_since = None
            while not done.is_set():
                link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                await asyncio.sleep(0.05)
                beat, pos = state.get("HEARTBEAT"), state.get("LOCAL_POSITION_NED")
                if beat is None or pos is None or beat.custom_mode != offboard or pos.z > -8.0:
                    continue
                airborne_since = airborne_since if airborne_since is not None else pos.time_boot_ms
                if pos.time_boot_ms - airborne_since >= 30_000:  # 30 s of its time into the formation
                    params = px4_do_set_mode_params("AUTO.LOITER")
                    link.send(M.MAVLink_command_long_message(2, 1, M.MAV_CMD_DO_SET_MODE, 0, *params, 0, 0, 0, 0))
                    return
        finally:
            await link.aclose()

    try:
        asyncio.run(body())
    except BaseException as exc:  # reported by the test, not lost in the thread
        errors.append(exc)
