"""The live world's senders over real UDP: ``sitl-fleet`` playing a scenario's traffic and target in
sim time, and the separate live-target process, heard by a pymavlink listener."""
from __future__ import annotations

import asyncio
import os
import re
import signal
import subprocess
import threading
import sys
import time
from collections import defaultdict

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.link import open_link
from protocol.track_report import report_from_message
from tests.fleet_process import GCS_RUN_TIMEOUT_S, GcsClient

# degE7 is 1.1 cm of latitude, altitudes are whole mm: a report's position is the script's within this.
POSITION_TOLERANCE_M = 0.03
LISTEN_TIMEOUT_S = 90.0  # wall time for a loaded two-core machine (the fleet's first ticks compile)

WORLD = """
description = "the live world's senders, all at once"
duration_s = 100.0
z_d_m = 10.0
planar = true
leader = 0
initial_positions_m = [[0.0, 0.0], [20.0, 0.0], [40.0, 0.0]]

[target]
kind = "live"
source = "follow-target"
system_id = 200
rate_hz = 5.0
[target.script]
kind = "waypoints"
points_m = [[60.0, 60.0, 10.0], [100.0, 60.0, 10.0], [100.0, 100.0, 10.0]]
speed_mps = 4.0

[[traffic]]
source = "adsb"
ident = 0xA1B2C3
callsign = "DEHBX"
rate_hz = 2.0
[traffic.script]
kind = "constant-velocity"
pos_m = [70.0, -300.0, 10.0]
vel_mps = [0.0, 7.0, 0.0]

[[traffic]]
source = "global-position"
ident = 60
rate_hz = 5.0
silences_s = [[6.0, 9.0]]
[traffic.script]
kind = "constant-velocity"
pos_m = [278.0, -151.0, 10.0]
vel_mps = [-3.5, 3.5, 0.0]
"""


class Listener:
    """Every message heard on one UDP port, with the sim time of the sending vehicle at that moment
    (its newest LOCAL_POSITION_NED's ``time_boot_ms``: the fleet streams one every tick)."""

    def __init__(self) -> None:
        self.clock_s: dict[int, float] = {}
        self.heartbeats_from: set[int] = set()
        self.heard: dict[tuple[str, int], list[tuple[float | None, object]]] = defaultdict(list)

    def on_message(self, msg) -> None:
        src = msg.get_srcSystem()
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.heartbeats_from.add(src)
        elif kind == "LOCAL_POSITION_NED":
            self.clock_s[src] = msg.time_boot_ms / 1e3
        elif kind in ("ADSB_VEHICLE", "FOLLOW_TARGET", "GLOBAL_POSITION_INT"):
            self.heard[(kind, src)].append((self.clock_s.get(src), msg))

    async def until(self, done, timeout_s: float = LISTEN_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            assert time.monotonic() < deadline, f"not heard in {timeout_s} s: {dict(self.heard).keys()}"
            await asyncio.sleep(0.05)


async def _listen(port: int, listener: Listener):
    return await open_link(f"udpin:127.0.0.1:{port}", source_system=250, source_component=M.MAV_COMP_ID_MISSIONPLANNER,
                           on_message=listener.on_message)


def _hear_fleet(sitl, path, *args: str, until_s: float, pace: tuple[str, ...] = ("--speedup", "4"),
                ask_adsb: tuple[int, ...] = ()) -> Listener:
    """What a listener on the fleet's ``--out`` hears until every vehicle's clock reaches ``until_s``
    (each vehicle streams its position report every tick, its heartbeat once a second); the vehicles
    ``ask_adsb`` (indices) are asked for their ADSB_VEHICLE stream at 10 Hz, as ArduCopter needs."""
    listen_port = free_udp_base(1)
    listener = Listener()

    async def main():
        link = await _listen(listen_port, listener)
        try:
            fleet = sitl("--scenario", str(path), *pace, "--out", f"udp:127.0.0.1:{listen_port}",
                         "--stream", "HEARTBEAT=1", "--stream", "LOCAL_POSITION_NED=40", *args, count=3)
            for i in ask_adsb:
                client = await GcsClient.connect(fleet.base_port + i, sysid=1 + i)
                ack = client.link.wait_for(lambda m: m.get_type() == "COMMAND_ACK", 10.0)
                client.link.send(M.MAVLink_command_long_message(1 + i, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                                M.MAVLINK_MSG_ID_ADSB_VEHICLE, 100_000, 0, 0, 0, 0, 0))
                assert (await ack).result == M.MAV_RESULT_ACCEPTED
                await client.link.aclose()
            await listener.until(lambda: min(listener.clock_s.values(), default=0.0) >= until_s)
        finally:
            await link.aclose()

    asyncio.run(main())
    return listener


def _scenario(tmp_path):
    path = tmp_path / "world.toml"
    path.write_text(WORLD)
    scenario = load_scenario(path)
    o = scenario.origin
    return path, scenario, GeoPoint(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)


def _off_script_m(msg, script, t_s: float, origin: GeoPoint) -> float:
    return float(np.linalg.norm(report_from_message(msg).pos_enu_m(origin) - script.position_m(t_s)))


@pytest.mark.parametrize("pace", [("--speedup", "4"), ("--lockstep", "--speedup", "8")])
def test_the_fleet_plays_its_scenarios_world_in_sim_time(pace, sitl, tmp_path):
    path, scenario, origin = _scenario(tmp_path)
    adsb, target = scenario.traffic[0].script, scenario.target
    vehicle = scenario.traffic[1].script
    listener = _hear_fleet(sitl, path, "--autopilot", "px4,ardupilot,px4", "--world-start", "0", until_s=14.0,
                           pace=pace, ask_adsb=(1,))
    heard = listener.heard
    # ADS-B: each vehicle's autopilot forwards it, PX4 each report (2 Hz), ArduCopter (asked for its stream) its
    # newest once a second, after two passes at once when it is first asked (its passes count from 0 s).
    # The aircraft flies north at 7 m/s along x = 70 m, so where a report has it says when it was made.
    for sysid, interval_s, settled in ((1, 0.5, 1), (2, 1.0, 2), (3, 0.5, 1)):
        reports = [(t, report_from_message(m)) for t, m in heard[("ADSB_VEHICLE", sysid)] if t is not None]
        assert len(reports) >= 10 / interval_s, (sysid, len(reports))
        made_s = np.array([(r.pos_enu_m(origin)[1] + 300.0) / 7.0 for _, r in reports])
        assert np.allclose(np.diff(made_s[settled:]), interval_s, atol=0.005), (sysid, np.diff(made_s))  # degE7: 1 cm
        for (clock_s, report), t in zip(reports, made_s):
            assert report.ident == 0xA1B2C3 and report.callsign == "DEHBX"
            assert np.linalg.norm(report.pos_enu_m(origin) - adsb.position_m(t)) < POSITION_TOLERANCE_M
            assert np.allclose(report.vel_enu_mps(), adsb.velocity_mps(t), atol=0.01)
            # Sent when made (PX4), or the stored one up to half a second later (ArduCopter); the listener's
            # clock is the vehicle's newest position report, at most a tick (25 ms) old.
            lag_s = clock_s - t
            assert -0.03 < lag_s < (0.03 if interval_s == 0.5 else 0.53), (sysid, clock_s, t)
    # MAVLink senders: from their own system ids, once each (on vehicle 1's link), stamped with sim time.
    for (kind, sysid), script, silent in ((("FOLLOW_TARGET", 200), target, None),
                                          (("GLOBAL_POSITION_INT", 60), vehicle, (6.0, 9.0))):
        msgs = [m for _, m in heard[(kind, sysid)]]
        stamps = np.array([report_from_message(m).sample_time_s for m in msgs])
        assert len(stamps) == len(set(stamps.tolist()))  # each report once, though three vehicles stream
        gaps = np.diff(stamps)[1:]  # the first report goes out at the fleet's first tick, 25 ms in
        stamps = stamps[1:]
        if silent is None:
            assert np.allclose(gaps, 0.2, atol=1e-3)
        else:
            assert np.allclose(np.delete(gaps, np.argmax(gaps)), 0.2, atol=1e-3)
            assert stamps[np.argmax(gaps)] == pytest.approx(5.8) and gaps.max() == pytest.approx(3.2)
        for t, msg in zip(stamps, msgs[1:]):
            assert _off_script_m(msg, script, t, origin) < POSITION_TOLERANCE_M
    assert {m.get_srcComponent() for _, m in heard[("FOLLOW_TARGET", 200)]} == {M.MAV_COMP_ID_MISSIONPLANNER}
    assert listener.heartbeats_from == {1, 2, 3}  # the senders never pose as autopilots


@pytest.mark.parametrize("option, kinds", [("--no-traffic", {"FOLLOW_TARGET"}),
                                            ("--no-target", {"ADSB_VEHICLE", "GLOBAL_POSITION_INT"})])
def test_no_traffic_and_no_target_leave_their_part_of_the_world_out(option, kinds, sitl, tmp_path):
    path, _, _ = _scenario(tmp_path)
    listener = _hear_fleet(sitl, path, "--world-start", "0", option, until_s=3.0)
    assert {kind for kind, _ in listener.heard} == kinds


def test_the_live_target_process_reports_on_its_own_clock_and_goes_silent_when_killed(tmp_path):
    scenario = load_scenario("live-target-silent")
    o = scenario.origin
    origin = GeoPoint(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    listen_port = free_udp_base(1)
    listener = Listener()
    process = None

    async def main():
        nonlocal process
        link = await _listen(listen_port, listener)
        try:
            process = subprocess.Popen([sys.executable, "-m", "sitl_sim.live_target", "--scenario", "live-target-silent",
                                        "--out", f"udp:127.0.0.1:{listen_port}", "--speedup", "20", "--sysid", "77"],
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            assert re.match(r"live-target: follow-target sysid 77 at 5 Hz", process.stdout.readline())
            heard = listener.heard[("FOLLOW_TARGET", 77)]
            await listener.until(lambda: heard and report_from_message(heard[-1][1]).sample_time_s >= 150.0)
            os.kill(process.pid, signal.SIGKILL)
            process.wait(10)
            await asyncio.sleep(0.1)  # what it sent before it died may still sit in this socket's queue (seen: one)
            count = len(heard)
            await asyncio.sleep(0.5)  # 10 s of its clock
            assert len(heard) == count
        finally:
            await link.aclose()
            if process is not None and process.poll() is None:
                process.kill()
                process.wait(10)

    asyncio.run(main())
    msgs = [m for _, m in listener.heard[("FOLLOW_TARGET", 77)]]
    stamps = np.array([report_from_message(m).sample_time_s for m in msgs])
    assert not ((stamps >= 100.0) & (stamps < 140.0)).any()
    before, after = stamps[stamps < 100.0], stamps[stamps >= 140.0]
    # Each report is stamped when it is sent, at or (its sleep's wake-up, 20x on a busy machine) after its grid
    # point: one report per 0.2 s grid cell, never two, and hardly a cell missed outside the silence.
    cells = np.floor(stamps * 5.0 + 1e-6)
    assert (np.diff(cells) >= 1).all()
    expected = int(cells.max()) + 1 - 200  # 40 s of silence
    assert len(cells) >= 0.9 * expected, (len(cells), expected)
    assert 99.0 <= before.max() < 100.0 and 140.0 <= after.min() < 141.0
    for t, msg in zip(stamps, msgs):
        assert np.linalg.norm(report_from_message(msg).pos_enu_m(origin) - scenario.target.position_m(t)) \
            < POSITION_TOLERANCE_M


@pytest.mark.slow
def test_the_world_starts_when_a_ground_station_has_the_fleet_up(sitl, gcs, tmp_path):
    from pymavlink import mavutil

    scenario = load_scenario("live-intruder-adsb")
    o = scenario.origin
    origin = GeoPoint(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)
    listen_port = free_udp_base(1)
    heard: list = []
    done = threading.Event()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{listen_port}", source_system=250)

    def listen() -> None:  # a thread of its own: gcs run below blocks this one
        while not done.is_set():
            msg = listener.recv_match(type=["ADSB_VEHICLE", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.2)
            if msg is not None:
                heard.append(msg)

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    try:
        fleet = sitl("--scenario", "live-intruder-adsb", "--speedup", "4", "--out", f"udp:127.0.0.1:{listen_port}",
                     count=3)
        urls = [f"udpout:127.0.0.1:{fleet.base_port + i}" for i in range(3)]
        flight = gcs("run", "live-intruder-adsb", "--duration", "10", "--no-dashboard", "--connect", *urls,
                     timeout_s=GCS_RUN_TIMEOUT_S)
    finally:
        done.set()
        thread.join(5)
        listener.close()
    assert flight.returncode == 0, flight.stderr
    first = next(i for i, m in enumerate(heard) if m.get_type() == "ADSB_VEHICLE")
    # Nothing before the world's start, and then the aircraft where its script has it at t = 0.
    assert np.linalg.norm(report_from_message(heard[first]).pos_enu_m(origin) - scenario.traffic[0].script.position_m(0.0)) \
        < POSITION_TOLERANCE_M
    said = (tmp_path / f"sitl-{fleet.base_port}.err").read_text()
    start_s = float(re.search(r"live world: starts at ([0-9.]+) s of sim time", said).group(1))
    for sysid in (1, 2, 3):
        heights = [(m.time_boot_ms / 1e3, m.relative_alt / 1e3) for m in heard
                   if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == sysid]
        assert min(h for t, h in heights if t < start_s) < 1.0, sysid  # it stood on the ground, the world waiting
        at_start = np.interp(start_s, *zip(*heights))
        assert at_start == pytest.approx(scenario.z_d_m, abs=0.25), sysid  # and it started once every one was up
    forwarders = {m.get_srcSystem() for m in heard[first:] if m.get_type() == "ADSB_VEHICLE"}
    assert forwarders == {1, 2, 3}
