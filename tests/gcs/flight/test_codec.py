"""``gcs run --codec batch`` against ``--codec pymavlink``: the same flight, the same bytes.

An in-process fleet serves three PX4 vehicles on one shared port, so the ground station's link
carries packed datagrams of every vehicle, and the batch path flies a short formation with a
``.tlog``. ``gcs replay`` of that log feeds every recorded packet, decoded by pymavlink one at
a time, to the same vehicles at the recorded ticks: it must give the live metrics exactly, so
the batch decoder left every vehicle where pymavlink's path would have. The setpoints the batch
path packs are pymavlink's bytes, sequence numbers included.
"""
from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.cli.main import main
from gcs.flight.demo import free_udp_base
from gcs.flight.fleet import Fleet
from gcs.flight.flight_log import FlightLog
from gcs.flight.raw_telemetry import RawTelemetry
from gcs.flight.run import FormationFlight, RunConfig
from gcs.flight.vehicle import Vehicle
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink
from protocol.frames import GeoPoint
from protocol.signing import SigningMAVLink
from sitl_sim.fleet import FleetConfig, SitlFleet

SCENARIO = "paper-three-continuous"
STREAMS_HZ = {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
              mavlink.MAVLINK_MSG_ID_ATTITUDE: 5.0, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0}
# What only the live run knows (as in tests/integration/test_tlog_replay.py).
LIVE_ONLY = {"links", "drops", "released", "planned_time_s", "lag", "verdict"}


def test_a_batch_flight_replays_by_pymavlink_to_its_live_metrics(tmp_path: Path):
    scenario = load_scenario(SCENARIO)
    tlog = tmp_path / "run.tlog"
    flushes = [0]

    async def body() -> dict[str, Any]:
        positions = scenario.initial_positions_m.copy()
        positions[:, 2] = 0.0
        origin = scenario.origin
        port = free_udp_base(1)
        config = FleetConfig(initial_positions_m=positions, origin=GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m),
                             autopilots=("px4",) * 3, shared_port=port, speedup=5.0, streams_hz=STREAMS_HZ,
                             boot="instant")
        sim = SitlFleet(config)
        await sim.open()
        stop = asyncio.Event()
        running = asyncio.get_running_loop().create_task(sim.run(stop))
        connect = Fleet.connect

        async def counting(*args: Any, **kwargs: Any) -> Fleet:
            fleet = await connect(*args, **kwargs)
            assert fleet.raw is not None
            flush = fleet.raw.flush

            def counted() -> None:
                flushes[0] += 1
                flush()
            fleet.raw.flush = counted  # type: ignore[method-assign]
            return fleet

        log = FlightLog(tlog)
        try:
            with pytest.MonkeyPatch.context() as patch:
                patch.setattr(Fleet, "connect", counting)
                result = await FormationFlight(scenario, RunConfig(urls=(f"udpout:127.0.0.1:{port}",), duration_s=3.0,
                                                                   heartbeat_timeout_s=20.0, codec="batch"),
                                               log=log).fly()
        finally:
            log.close()
            stop.set()
            await running
            await sim.close()
        assert result.metrics is not None
        return result.metrics

    live = asyncio.run(body())
    assert flushes[0] > 0 and not live["released"] and live["setpoints_sent"] == 3 * 60
    out = tmp_path / "replayed.json"
    assert main(["replay", str(tlog), "--metrics-json", str(out)]) == 0
    replayed = json.loads(out.read_text())
    for key, value in live.items():
        if key not in LIVE_ONLY:
            assert replayed[key] == value, key


class CapturingLink:
    """What a vehicle's link does with a setpoint (pack with its codec, advance its sequence, send),
    keeping the frames."""

    def __init__(self) -> None:
        self.mav = SigningMAVLink(None, srcSystem=255, srcComponent=190)
        self.frames: list[bytes] = []

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.send_bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def send_bytes(self, frame: bytes) -> None:
        self.frames.append(bytes(frame))


@pytest.mark.parametrize("form", ["full", "position"])
def test_packed_setpoints_are_the_bytes_and_counts_of_one_by_one(form: str):
    """Two links (one shared by two vehicles, one released), clocks at odd milliseconds, one not
    known yet: the batch gives each link the frames the per-vehicle path gives, in order."""
    rng = np.random.default_rng(7)

    def fleet(pack: bool) -> tuple[Fleet, list[CapturingLink]]:
        links = [CapturingLink(), CapturingLink()]
        links[0].mav.seq = 250  # wraps within the batch
        vehicles = []
        for i, (link, sysid, t) in enumerate(zip((links[0], links[0], links[1], links[1]), (1, 2, 3, 4),
                                                  (12.3455, None, 4294967.2955, 3.0))):
            vehicle = Vehicle("udpout:127.0.0.1:1", fleet_origin=GeoPoint(47.0, 8.0, 400.0))
            vehicle.system_id, vehicle.component_id, vehicle.link = sysid, 1, link  # type: ignore[assignment]
            vehicle.origin_enu_m = np.array([float(i), -2.0 * i, 0.5])
            vehicle.clock.time_s = t
            vehicle.setpoints.form = form  # type: ignore[assignment]
            vehicles.append(vehicle)
        vehicles[3].released = "left OFFBOARD"
        fleet = Fleet(vehicles)
        fleet._pack_setpoints = pack
        return fleet, links

    packed, packed_links = fleet(True)
    single, single_links = fleet(False)
    for _ in range(3):
        pos, vel, acc = (rng.normal(scale=50.0, size=(4, 3)) for _ in range(3))
        packed.send_setpoints(pos, vel, acc)
        single.send_setpoints(pos, vel, acc)
    assert [link.frames for link in packed_links] == [link.frames for link in single_links]
    assert [len(link.frames) for link in packed_links] == [6, 3]
    assert [v.setpoints.sent for v in packed] == [v.setpoints.sent for v in single] == [3, 3, 3, 0]
    assert [link.mav.seq for link in packed_links] == [link.mav.seq for link in single_links]


def test_a_flush_hands_each_vehicle_its_reports_in_arrival_order_as_decoded_ones_would():
    """Reports and a HEARTBEAT behind them, a second report of one vehicle in the same pass, a bad frame
    for pymavlink's path: each vehicle ends where decoding them one by one leaves it."""
    origin = GeoPoint(47.0, 8.0, 400.0)

    async def body() -> None:
        raw = RawTelemetry()

        class Router:
            """What RawTelemetry needs of a LinkRouter: its vehicles and delivery."""

            def __init__(self, vehicles: dict[int, Vehicle]) -> None:
                self.vehicles = vehicles
                self.delivered: list[str] = []
                self.link = self

            def deliver(self, msg: mavlink.MAVLink_message) -> None:
                self.delivered.append(msg.get_type())
                vehicle = self.vehicles.get(msg.get_srcSystem())
                if vehicle is not None:
                    vehicle.receive(msg)

            def decode_raw(self, frame: bytes) -> mavlink.MAVLink_message | None:
                return mavlink.MAVLink(None).decode(bytearray(frame))

        def vehicles() -> dict[int, Vehicle]:
            fleet = {}
            for sysid in (1, 2):
                vehicle = Vehicle("udpout:127.0.0.1:1", fleet_origin=origin)
                vehicle.system_id, vehicle.component_id = sysid, 1
                vehicle.autopilot, vehicle.mav_type = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR
                fleet[sysid] = vehicle
            return fleet

        senders = {sysid: mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1) for sysid in (1, 2, 9)}
        frames = []
        for sysid, t_ms, x in ((1, 1000, 1.0), (2, 1000, 2.0), (1, 1050, 1.1), (9, 1000, 5.0)):
            frames.append(mavlink.MAVLink_local_position_ned_message(t_ms, x, 0.5, -10.0, 0.1, 0.0, 0.0)
                          .pack(senders[sysid]))
        frames.append(mavlink.MAVLink_attitude_message(1050, 0.1, -0.2, 0.0, 0.0, 0.0, 0.0).pack(senders[2]))
        impossible = mavlink.MAVLink_local_position_ned_message(1100, 1e9, 0.0, 0.0, 0.0, 0.0, 0.0).pack(senders[2])
        heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(senders[1])

        batched, decoded = vehicles(), vehicles()
        router = Router(batched)
        raw._take(router, frames[:3], None)  # type: ignore[arg-type]
        assert raw.defer(router, mavlink.MAVLink(None).decode(bytearray(heartbeat)))  # type: ignore[arg-type]
        raw._take(router, frames[3:] + [impossible], None)  # type: ignore[arg-type]
        raw.flush()
        assert not raw.defer(router, mavlink.MAVLink(None).decode(bytearray(heartbeat)))  # type: ignore[arg-type]
        assert router.delivered == ["HEARTBEAT", "LOCAL_POSITION_NED"]  # system 9 is no vehicle: as ever
        for buf in frames[:3] + [heartbeat] + frames[3:] + [impossible]:
            msg = mavlink.MAVLink(None).decode(bytearray(buf))
            if msg.get_srcSystem() in decoded:
                decoded[msg.get_srcSystem()].receive(msg)
        for sysid in (1, 2):
            a, b = batched[sysid], decoded[sysid]
            assert a.local_position is not None and b.local_position is not None
            assert a.local_position.time_s == b.local_position.time_s
            assert np.array_equal(a.local_position.pos_ned_m, b.local_position.pos_ned_m)
            assert np.array_equal(a.local_position.vel_ned_mps, b.local_position.vel_ned_mps)
            assert (a.time_s, a.heartbeat_time_s, a.tilt_rad, a.position_updates, a.rejected_messages) == \
                (b.time_s, b.heartbeat_time_s, b.tilt_rad, b.position_updates, b.rejected_messages)
        assert batched[1].heartbeat_time_s == 1.05 and batched[2].rejected_messages == 1

    asyncio.run(body())
