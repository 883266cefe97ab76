"""``sitl-fleet --codec batch`` against ``--codec pymavlink``: the same datagrams on the wire, and the batch's
own bookkeeping (places, sequence numbers)."""
from __future__ import annotations

import asyncio
import socket

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.impairment import ImpairmentConfig
from sitl_sim.fleet import Fault, FleetConfig, FleetError, SitlFleet
from sitl_sim.frame_batch import FrameBatch
from sitl_sim.telemetry import FleetTelemetry

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
TICKS = 160  # 4 s of sim time at 40 Hz: through the short boot (EKF origin) and a changed rate
STREAMS = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_ATTITUDE: 5.0,
           M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0}


def _positions(count: int) -> np.ndarray:
    return np.array([[12.0 * i, 3.0 * (i % 2), 0.0] for i in range(count)])


async def _record(codec: str, *, shared: bool, count: int, tap: bool) -> tuple[list[bytes], list[bytes]]:
    """Tick a fleet that streams to a socket of ours (``--out``); every datagram it received, and the tapped frames."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sink.setblocking(False)
    config = FleetConfig(
        initial_positions_m=_positions(count), origin=ORIGIN, autopilots=("px4", "ardupilot") * (count // 2),
        base_port=free_udp_base(count), shared_port=free_udp_base(1) if shared else None,
        outs=(f"udp:127.0.0.1:{sink.getsockname()[1]}",), streams_hz=STREAMS, codec=codec,
        # Loss and duplication are drawn per sent datagram: the same draws only for the same datagrams.
        impairment=ImpairmentConfig(loss=0.05, duplicate=0.05, seed=3),
        faults=(Fault("outage", 2, 1.0, 2.0),))
    fleet = SitlFleet(config)
    await fleet.open()
    tapped: list[bytes] = []
    if tap:
        links = [port.link for port in fleet.ports] or fleet.links
        for link in links:
            link.packet_tap = lambda direction, frame: tapped.append(frame)
    datagrams: list[bytes] = []
    try:
        for tick in range(TICKS):
            if tick == 40:  # a ground station changes one vehicle's rates; another one says something
                fleet.endpoints[0].streams.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 25_000)
                fleet.endpoints[-1].streams.set_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 200_000)
                fleet.autopilots[1].say(M.MAV_SEVERITY_INFO, "between the reports")
            fleet.tick()
            while True:
                try:
                    datagrams.append(sink.recv(65535))
                except BlockingIOError:
                    break
    finally:
        await fleet.close()
        sink.close()
    return datagrams, tapped


@pytest.mark.parametrize("shared", [False, True], ids=["port per vehicle", "shared port"])
def test_batch_and_pymavlink_put_the_same_bytes_on_the_wire(shared):
    batch, batch_tap = asyncio.run(_record("batch", shared=shared, count=6, tap=True))
    reference, reference_tap = asyncio.run(_record("pymavlink", shared=shared, count=6, tap=True))
    assert batch == reference
    assert batch_tap == reference_tap
    parser = M.MAVLink(None)
    ids = {msg.get_msgId() for datagram in reference for msg in parser.parse_buffer(datagram) or []}
    # The test means something only if the batched messages, and others between them, were on the wire.
    assert {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_STATUSTEXT,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_HEARTBEAT} <= ids
    if shared:  # several frames to a datagram
        assert max(len(d) for d in reference) > 300


def test_a_signing_fleet_packs_message_by_message():
    config = FleetConfig(initial_positions_m=_positions(2), origin=ORIGIN, autopilots=("px4",) * 2,
                         signing_key=bytes(range(32)), codec="batch")
    assert not SitlFleet(config)._batching
    assert SitlFleet(FleetConfig(initial_positions_m=_positions(2), origin=ORIGIN, autopilots=("px4",) * 2))._batching


def test_an_unknown_codec_is_refused():
    with pytest.raises(FleetError, match="--codec"):
        FleetConfig(initial_positions_m=_positions(2), origin=ORIGIN, autopilots=("px4",) * 2, codec="fast")


class _Voice:
    """A vehicle's voice that keeps what it is given."""

    def __init__(self, system_id: int) -> None:
        self.mav = M.MAVLink(None, srcSystem=system_id, srcComponent=M.MAV_COMP_ID_AUTOPILOT1)
        self.sent: list[bytes] = []

    def send_bytes(self, buf: bytes) -> None:
        self.sent.append(buf)


def test_a_batched_frame_keeps_its_place_and_its_sequence_number():
    rng = np.random.default_rng(7)
    state = rng.normal(size=(3, 12))
    telemetry = FleetTelemetry(state=state, thrust_n=np.ones(3), home_enu_m=np.zeros((3, 3)), origin=ORIGIN)
    voices = [_Voice(1), _Voice(2), _Voice(3)]
    voices[1].mav.seq = 255  # wraps
    heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
    batch = FrameBatch(telemetry, now_s=1.2345)
    for i, voice in enumerate(voices):
        batch.send(voice, heartbeat)
        batch.reserve(voice, i, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        batch.send(voice, heartbeat)
    batch.reserve(voices[2], 2, M.MAVLINK_MSG_ID_ATTITUDE)
    assert all(not voice.sent for voice in voices)  # nothing leaves before the flush
    batch.flush()
    for i, voice in enumerate(voices):
        reference = M.MAVLink(None, srcSystem=i + 1, srcComponent=M.MAV_COMP_ID_AUTOPILOT1)
        reference.seq = 255 if i == 1 else 0
        expected = []
        for msg in (heartbeat, M.MAVLink_local_position_ned_message(1234, *telemetry.local_ned[i]), heartbeat):
            expected.append(msg.pack(reference))
            reference.seq = (reference.seq + 1) & 0xFF
        if i == 2:
            expected.append(M.MAVLink_attitude_message(1234, *telemetry.attitude[i]).pack(reference))
            reference.seq = (reference.seq + 1) & 0xFF
        assert voice.sent == expected
        assert voice.mav.seq == reference.seq


def _setpoint(target: int, frame: int, mask: int, values: list[float]) -> M.MAVLink_message:
    return M.MAVLink_set_position_target_local_ned_message(1234, target, 1, frame, mask, *values)


async def _receive_setpoints(codec: str, *, shared: bool) -> list:
    """Send one fleet datagrams of setpoints (good, broadcast, refused, corrupt, in an outage); what it made of them."""
    count = 4
    config = FleetConfig(initial_positions_m=_positions(count), origin=ORIGIN, autopilots=("px4", "ardupilot") * 2,
                         base_port=free_udp_base(count), shared_port=free_udp_base(1) if shared else None,
                         codec=codec, boot="instant", faults=(Fault("outage", 4, 0.0, 100.0),))
    fleet = SitlFleet(config)
    await fleet.open()
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    rng = np.random.default_rng(11)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        fleet.tick()  # the outage starts
        position_only = 0b0000_1111_1111_1000
        for round_ in range(3):
            frames = []
            for sysid in (1, 2, 3, 4, 0):  # 0: to every vehicle
                values = rng.normal(scale=20.0, size=11).tolist()
                frames.append(_setpoint(sysid, M.MAV_FRAME_LOCAL_NED, position_only if sysid % 2 else 0,
                                        values).pack(gcs))
            frames.append(_setpoint(2, M.MAV_FRAME_BODY_NED, 0, [1.0] * 11).pack(gcs))
            frames.append(_setpoint(1, M.MAV_FRAME_LOCAL_NED, 0, [float("nan")] + [0.0] * 10).pack(gcs))
            corrupt = bytearray(frames[0])
            corrupt[-1] ^= 0xFF  # bad CRC
            frames.append(bytes(corrupt))
            frames.append(M.MAVLink_command_long_message(3, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
                          .pack(gcs))
            if shared:
                datagrams = [b"".join(frames)]
                addresses = [fleet.ports[0].link.local_address]
            else:  # each vehicle its own frames
                datagrams = [b"".join(frames)] * count
                addresses = [endpoint.link.local_address for endpoint in fleet.endpoints]
            for datagram, address in zip(datagrams, addresses):
                sock.sendto(datagram, address)
            await asyncio.sleep(0.05)
            fleet.tick()
            if round_ == 0:  # the stream has begun: in the mode that flies it, armed
                for ap in fleet.autopilots:
                    ap.set_mode(ap.facts.external_mode)
                    ap.arm(True, force=True)
        stats = [link.stats for link in fleet.links]
        return [[(None if ap.target is None else
                  (ap.target.pos_m, ap.target.vel_mps, ap.target.acc_mps2, ap.target.yaw_rad, ap.target.yaw_rate_radps))
                 for ap in fleet.autopilots],
                [s.count for s in fleet.setpoints], [e.rejected_packets for e in fleet.endpoints],
                fleet.dropped_in_outage, [(s.rx_packets, s.parse_errors, s.callback_errors) for s in stats],
                [ap.events for ap in fleet.autopilots]]
    finally:
        sock.close()
        await fleet.close()


@pytest.mark.parametrize("shared", [False, True], ids=["port per vehicle", "shared port"])
def test_setpoints_read_in_one_pass_do_what_decoded_ones_do(shared):
    batch = asyncio.run(_receive_setpoints("batch", shared=shared))
    reference = asyncio.run(_receive_setpoints("pymavlink", shared=shared))
    np.testing.assert_equal(batch, reference)
    targets, counts, rejected, outage_drops, stats, _ = reference
    # Both paths taken: setpoints flown and refused, dropped in the outage, corrupt frames counted.
    assert sum(t is not None for t in targets) >= 2 and counts[0] > 0 and sum(rejected) > 0 and outage_drops > 0
    assert all(parse_errors > 0 for _, parse_errors, _ in stats)


def test_setpoints_taken_raw_are_handled_before_the_next_tick_or_the_next_decoded_message():
    async def body() -> list[int]:
        config = FleetConfig(initial_positions_m=_positions(1), origin=ORIGIN, autopilots=("px4",),
                             base_port=free_udp_base(1), codec="batch", boot="instant")
        fleet = SitlFleet(config)
        await fleet.open()
        gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        address = fleet.endpoints[0].link.local_address
        counts = []
        try:
            for _ in range(2):
                sock.sendto(_setpoint(1, M.MAV_FRAME_LOCAL_NED, 0, [0.0] * 11).pack(gcs), address)
                await asyncio.sleep(0.05)
                counts.append(fleet.setpoints[0].count)  # still waiting
            sock.sendto(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
                        .pack(gcs), address)
            await asyncio.sleep(0.05)
            counts.append(fleet.setpoints[0].count)  # handled before the mode change
            counts.append(fleet.autopilots[0].mode == "OFFBOARD")
            sock.sendto(_setpoint(1, M.MAV_FRAME_LOCAL_NED, 0, [0.0] * 11).pack(gcs), address)
            await asyncio.sleep(0.05)
            fleet.tick()
            counts.append(fleet.setpoints[0].count)  # handled at the tick
        finally:
            sock.close()
            await fleet.close()
        return counts

    assert asyncio.run(body()) == [0, 0, 2, True, 3]
