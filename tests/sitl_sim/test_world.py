"""The live world in the fleet: when it starts, who sends what, and the options' one-line errors."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from gcs.formation.targets import StaticTarget
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET
from sitl_sim import live_target
from sitl_sim.autopilot import make_autopilot
from sitl_sim.cli import build_parser, main
from sitl_sim.endpoint import VehicleEndpoint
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


class Endpoint(VehicleEndpoint):
    """A real vehicle endpoint on a :class:`FakeLink`, noting every message it is handed."""

    def __init__(self, sysid: int, family: str) -> None:
        super().__init__(autopilot=make_autopilot(family, system_id=sysid, home_enu_m=np.zeros(3)),
                         link=FakeLink(sysid), fleet_origin=ORIGIN, clock=lambda: 0.0, read_state=lambda: None)
        self.heard: list = []

    def on_message(self, msg) -> None:
        self.heard.append(msg)
        super().on_message(msg)


def _endpoint(sysid: int, family: str) -> Endpoint:
    return Endpoint(sysid, family)


def _world(**kwargs):
    endpoints = [_endpoint(1, "px4"), _endpoint(2, "ardupilot")]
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


def _streamed_adsb(endpoint: Endpoint, t_s: float):
    """What an ArduCopter endpoint's ADSB_VEHICLE stream sends at ``t_s`` (None: nothing), sent on its link."""
    msg = endpoint.telemetry.builders[M.MAVLINK_MSG_ID_ADSB_VEHICLE](t_s, None)
    if msg is not None:
        endpoint.link.send(msg)
    return msg


def test_adsb_goes_out_from_every_vehicle_and_a_mavlink_sender_once():
    world, (px4, ardupilot) = _world(start_s=0.0)
    for k in range(41):  # 1 s of 40 Hz ticks
        world.tick(k * 0.025, heights_m=[0.0, 0.0], armed=[False, False], radio_up=[True, True])
    assert [m.get_type() for m in px4.link.sent] == ["ADSB_VEHICLE"] * 3  # t = 0, 0.5, 1.0, as heard
    assert all(m.get_srcSystem() == 1 for m in px4.link.sent)
    assert ardupilot.link.sent == []  # ArduCopter streams ADS-B only when asked
    assert _streamed_adsb(ardupilot, 1.0).get_srcSystem() == 2
    assert len(px4.link.frames) == 6 and ardupilot.link.frames == []  # FOLLOW_TARGET on the first link only
    assert [m.get_type() for m in ardupilot.heard] == ["FOLLOW_TARGET"] * 6  # every vehicle hears it
    assert world.summary().startswith("live world: 2 senders, 6 MAVLink reports sent, 4 ADSB_VEHICLE forwarded")


def test_arducopter_streams_adsb_once_asked():
    _, (_, ardupilot) = _world(start_s=0.0)
    assert ardupilot.streams.set_interval(M.MAVLINK_MSG_ID_ADSB_VEHICLE, 100_000) == M.MAV_RESULT_ACCEPTED
    assert ardupilot.streams.intervals_s[M.MAVLINK_MSG_ID_ADSB_VEHICLE] == pytest.approx(0.1)


def test_px4_passes_on_the_flags_it_maps_and_arducopter_all_it_heard():
    world, (px4, ardupilot) = _world(start_s=0.0)
    world.tick(0.0, heights_m=[0.0, 0.0], armed=[False, False], radio_up=[True, True])
    (via_px4,), via_ardupilot = px4.link.sent, _streamed_adsb(ardupilot, 0.0)
    assert via_ardupilot.flags & M.ADSB_FLAGS_VERTICAL_VELOCITY_VALID and via_ardupilot.flags & M.ADSB_FLAGS_SIMULATED
    assert via_px4.flags == via_ardupilot.flags & ~(M.ADSB_FLAGS_VERTICAL_VELOCITY_VALID | M.ADSB_FLAGS_SIMULATED)
    assert via_px4.flags & M.ADSB_FLAGS_VALID_VELOCITY


def test_a_vehicle_whose_radio_is_down_neither_forwards_nor_hears():
    world, (px4, ardupilot) = _world(start_s=0.0)
    world.tick(0.0, heights_m=[0.0, 0.0], armed=[False, False], radio_up=[True, False])
    assert len(px4.link.sent) == 1 and len(px4.heard) == 1
    assert _streamed_adsb(ardupilot, 0.0) is None and ardupilot.heard == []


def test_a_sender_on_a_vehicles_system_id_is_refused():
    with pytest.raises(TrafficError, match="system id 2 is a vehicle of the fleet"):
        FleetWorld([ScriptedSender(source=SOURCE_FOLLOW_TARGET, ident=2, script=HERE, rate_hz=5.0)],
                   [_endpoint(1, "px4"), _endpoint(2, "px4")], origin=ORIGIN)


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


def test_a_shard_other_than_the_first_leaves_the_mavlink_senders_to_it():
    from gcs.scenarios.scenario import load_scenario
    from sitl_sim.cli import _world

    scenario = load_scenario("live-target-turns")
    first, second = (_world(build_parser().parse_args(["--scenario", "live-target-turns", "--shard", shard]), scenario)
                     for shard in ("0/2", "1/2"))
    assert [s.label for s in first["world"]] == ["follow-target sysid 200"]
    assert second == {}


def test_an_adsb_vehicle_on_a_vehicles_link_is_its_receivers_report_and_forwarded():
    from protocol.track_report import TrackReport, adsb_vehicle_message

    receiver = M.MAVLink(None, srcSystem=1, srcComponent=M.MAV_COMP_ID_ADSB)
    report = TrackReport.from_enu(source=SOURCE_ADSB, ident=0x123456, pos_enu_m=np.array([300.0, 0.0, 50.0]),
                                  vel_enu_mps=np.array([0.0, 40.0, 0.0]), origin=ORIGIN, callsign="DLH1")
    heard = M.MAVLink(None).parse_char(adsb_vehicle_message(receiver, report).pack(receiver))
    px4, ardupilot = _endpoint(1, "px4"), _endpoint(2, "ardupilot")
    for endpoint in (px4, ardupilot):
        endpoint.on_message(heard)
    (forwarded,) = px4.link.sent  # at once
    assert ardupilot.link.sent == []  # in its stream
    for endpoint, msg in ((px4, forwarded), (ardupilot, _streamed_adsb(ardupilot, 0.0))):
        assert msg.get_type() == "ADSB_VEHICLE" and msg.get_srcSystem() == endpoint.sysid
        assert (msg.ICAO_address, msg.lat, msg.lon, msg.heading, msg.hor_velocity) == (
            heard.ICAO_address, heard.lat, heard.lon, heard.heading, heard.hor_velocity)
