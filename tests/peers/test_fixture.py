"""The real-peer fixture: instances answer where it says, get distinct ports, and never outlive it."""
from __future__ import annotations

import asyncio
import os

import pytest

from protocol.dialect import mavlink
from protocol.link import open_link
from benchmarks import peers
from benchmarks.peers import PeerNotFound, PeerSet, bound_ports, find_launcher

GCS_SYSID = 255
HEARTBEAT_TIMEOUT_S = 10.0


def _is_autopilot_heartbeat(autopilot: int, sysid: int):
    return lambda m: (m.get_type() == "HEARTBEAT" and m.autopilot == autopilot
                      and m.get_srcSystem() == sysid and m.get_srcComponent() == 1)


async def _heartbeat(url: str, autopilot: int, sysid: int) -> mavlink.MAVLink_heartbeat_message:
    link = await open_link(url, source_system=GCS_SYSID, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    try:
        return await link.wait_for(_is_autopilot_heartbeat(autopilot, sysid), HEARTBEAT_TIMEOUT_S)
    finally:
        await link.aclose()


async def test_arducopter_answers_with_its_heartbeat_on_its_tcp_port(arducopter) -> None:
    (peer,) = arducopter(1, sysids=[42])
    heartbeat = await _heartbeat(peer.url, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 42)
    assert heartbeat.type == mavlink.MAV_TYPE_QUADROTOR
    assert peer.url == f"tcp:127.0.0.1:{5760 + 10 * peer.instance}"


async def test_px4_sends_its_heartbeat_to_the_ground_station_port(px4) -> None:
    (peer,) = px4(1)
    assert peer.sysid == peer.instance + 1
    assert peer.url == f"udpin:127.0.0.1:{14540 + peer.instance}"
    heartbeat = await _heartbeat(peer.url, mavlink.MAV_AUTOPILOT_PX4, peer.sysid)
    assert heartbeat.type == mavlink.MAV_TYPE_QUADROTOR


async def test_two_instances_of_each_at_once_get_distinct_ports(arducopter, px4) -> None:
    copters = arducopter(2, sysids=[11, 12])
    px4s = px4(2)
    peers = copters + px4s
    assert len({(p.family, p.instance) for p in peers}) == 4
    all_ports = [port for p in peers for port in p.ports]
    assert len(all_ports) == len(set(all_ports))
    for copter in copters:
        assert set(copter.ports) <= bound_ports(copter.pid)
    for vehicle in px4s:  # what it binds itself; 14540+I and the other send-to ports are ours
        assert {("udp", 14580 + vehicle.instance), ("udp", 18570 + vehicle.instance)} <= bound_ports(vehicle.pid)
    await asyncio.gather(*(_heartbeat(p.url, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, p.sysid) for p in copters),
                         *(_heartbeat(p.url, mavlink.MAV_AUTOPILOT_PX4, p.sysid) for p in px4s))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_no_process_of_theirs_is_left_after_the_fixture_even_when_the_test_fails() -> None:
    for family in ("arducopter", "px4"):
        try:
            find_launcher(family)
        except PeerNotFound as exc:
            pytest.skip(str(exc))
    pids = []
    with pytest.raises(RuntimeError, match="the test failed"), PeerSet() as peers:
        started = peers.arducopter(1) + peers.px4(1)
        pids = [p.pid for p in started]
        folders = [p.workdir for p in started]
        assert all(_alive(pid) for pid in pids)
        raise RuntimeError("the test failed")
    assert pids and not any(_alive(pid) or _group_alive(pid) for pid in pids)
    assert not any(folder.exists() for folder in folders)


def test_a_missing_launcher_says_where_it_was_looked_for(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("FORMATION_PX4", str(tmp_path))
    with pytest.raises(PeerNotFound, match=f"FORMATION_PX4={tmp_path} is not an executable run-px4"):
        find_launcher("px4")
    monkeypatch.delenv("FORMATION_ARDUCOPTER", raising=False)
    monkeypatch.setattr(peers, "SHARED_PEERS", tmp_path)
    with pytest.raises(PeerNotFound, match="FORMATION_ARDUCOPTER unset and .*/arducopter/run-arducopter"):
        find_launcher("arducopter")
