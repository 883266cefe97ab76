"""The live world in the fleet: when it starts, who sends what, and the options' one-line errors."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from gcs.formation.targets import StaticTarget
from protocol.ardupilot import ARDUCOPTER
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.px4 import PX4
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET
from sitl_sim import live_target
from sitl_sim.cli import build_parser, main
from sitl_sim.traffic import ScriptedSender, TrafficError
from sitl_sim.world import FleetWorld

ORIGIN = GeoPoint(lat_deg=53.567, lon_deg=10.106, alt_m=10.0)
HERE = StaticTarget(pos_m=np.array([50.0, 0.0, 10.0]))


class FakeLink:
    def __init__(self, sysid: int) -> None:
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.sent: list = []
        self.frames: list[bytes] = []

    def send(self, msg) -> None:
        msg.pack(self.mav)
        self.sent.append(msg)

    def send_bytes(self, buf: bytes) -> None:
        self.frames.append(buf)


def _endpoint(sysid: int, family):
    heard: list = []
    return SimpleNamespace(sysid=sysid, autopilot=SimpleNamespace(facts=family), link=FakeLink(sysid),
                           on_message=heard.append, heard=heard)


def _world(**kwargs):
    endpoints = [_endpoint(1, PX4), _endpoint(2, ARDUCOPTER)]
    senders = [ScriptedSender(source=SOURCE_ADSB, ident=0xABC, script=HERE, rate_hz=2.0),
               ScriptedSender(source=SOURCE_FOLLOW_TARGET, ident=200, script=HERE, rate_hz=5.0)]
    return FleetWorld(senders, endpoints, origin=ORIGIN, **kwargs), endpoints


def test_the_world_waits_until_every_vehicle_is_armed_at_the_altitude():
    world, endpoints = _world(start_s=None, start_altitude_m=10.0)
    for heights, armed in (([0.0, 0.0], [False, False]), ([9.9, 5.0], [True, True]), ([10.0, 10.1], [True, False])):
        world.tick(1.0, heights_m=heights, armed=armed, radio_up=[True, True])
        assert world.start_s is None
    assert not any(e.link.sent or e.link.frames or e.heard for e in endpoints)
    world.tick(7.5, heights_m=[10.1, 9.85], armed=[True, True], radio_up=[True, True])
    assert world.start_s == 7.5
    target = M.MAVLink(None).parse_char(endpoints[0].link.frames[0])
    assert target.get_type() == "FOLLOW_TARGET" and target.timestamp == 7500  # the sender's clock: sim time
    assert target.get_srcSystem() == 200


def test_adsb_goes_out_from_every_vehicle_and_a_mavlink_sender_once():
    world, (px4, ardupilot) = _world(start_s=0.0)
    for k in range(41):  # 1 s of 40 Hz ticks
        world.tick(k * 0.025, heights_m=[0.0, 0.0], armed=[False, False], radio_up=[True, True])
    assert [m.get_type() for m in px4.link.sent] == ["ADSB_VEHICLE"] * 3  # t = 0, 0.5, 1.0
    assert [m.get_type() for m in ardupilot.link.sent] == ["ADSB_VEHICLE"] * 2  # t = 0, 1.0
    assert all(m.get_srcSystem() == e.sysid for e in (px4, ardupilot) for m in e.link.sent)
    assert len(px4.link.frames) == 6 and ardupilot.link.frames == []  # FOLLOW_TARGET on the first link only
    assert [m.get_type() for m in ardupilot.heard] == ["FOLLOW_TARGET"] * 6  # every vehicle hears it
    assert world.summary().startswith("live world: 2 senders, 6 MAVLink reports sent, 5 ADSB_VEHICLE forwarded")


def test_a_vehicle_whose_radio_is_down_neither_forwards_nor_hears():
    world, (px4, ardupilot) = _world(start_s=0.0)
    world.tick(0.0, heights_m=[0.0, 0.0], armed=[False, False], radio_up=[False, True])
    assert px4.link.sent == px4.link.frames == px4.heard == []
    assert len(ardupilot.link.sent) == 1 and len(ardupilot.heard) == 1


def test_a_sender_on_a_vehicles_system_id_is_refused():
    with pytest.raises(TrafficError, match="system id 2 is a vehicle of the fleet"):
        FleetWorld([ScriptedSender(source=SOURCE_FOLLOW_TARGET, ident=2, script=HERE, rate_hz=5.0)],
                   [_endpoint(1, PX4), _endpoint(2, PX4)], origin=ORIGIN)


@pytest.mark.parametrize("text", ["-1", "soon", "nan"])
def test_a_bad_world_start_is_one_line(text, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["--world-start", text])
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


SCENARIO = """
description = "world"
duration_s = 10.0
z_d_m = 10.0
planar = {planar}
leader = 0
initial_positions_m = [[0.0, 0.0], [20.0, 0.0]]
[target]
kind = "live"
source = "follow-target"
system_id = {sysid}
[target.script]
kind = "static"
pos_m = [50.0, 0.0, 10.0]
"""


@pytest.mark.parametrize("planar, sysid, args, words", [
    ("true", 2, [], "follow-target sysid 2: system id 2 is a vehicle of the fleet"),
    ("false", 200, [], "--world-start up: scenario 'world' is not planar"),
])
def test_sitl_fleet_refuses_a_world_it_cannot_play_in_one_line(planar, sysid, args, words, tmp_path, capsys):
    path = tmp_path / "world.toml"
    path.write_text(SCENARIO.format(planar=planar, sysid=sysid))
    assert main(["--scenario", str(path), "--base-port", str(free_udp_base(2)), *args]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1, err


def test_the_live_target_needs_a_live_target(capsys):
    assert live_target.main(["--scenario", "paper-three", "--out", "udp:127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "has no live target" in err and err.count("\n") == 1
