import asyncio
import math
import random

import pytest

from protocol.dialect import mavlink
from protocol.link import Link, LinkClosed, LinkError, LinkOpenError, LinkTimeout, TcpLink, UdpLink
from protocol.link_stats import LinkStats
from tests.protocol.helpers import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    VEHICLE_SYSTEM,
    eventually,
    heartbeat,
    link_pool,
    of_type,
    vehicle_and_gcs,
)

WAIT_S = 1.0


def ports(addresses: tuple[tuple[str, int], ...]) -> list[int]:
    return [port for _, port in addresses]


def packer(system: int = 42, component: int = 7) -> mavlink.MAVLink:
    """An independent pymavlink encoder, for frames the link under test did not build."""
    return mavlink.MAVLink(None, srcSystem=system, srcComponent=component)


def pack(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message, *, mavlink1: bool = False) -> bytes:
    buf = msg.pack(mav, force_mavlink1=mavlink1)
    mav.seq = (mav.seq + 1) % 256
    return buf


async def test_udp_messages_flow_both_ways() -> None:
    received: list[mavlink.MAVLink_message] = []
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_, on_message=received.append)

        at_vehicle = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send(heartbeat())
        msg = await at_vehicle
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (GCS_SYSTEM, GCS_COMPONENT)
        assert received == [msg]
        assert ports(vehicle.peers) == [gcs.local_address[1]]

        at_gcs = gcs.wait_for(of_type("SYS_STATUS"), WAIT_S)
        vehicle.send(mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0))
        reply = await at_gcs
        assert reply.get_srcSystem() == VEHICLE_SYSTEM
        assert reply.voltage_battery == 12000

        assert (gcs.stats.tx_packets, gcs.stats.rx_packets) == (1, 1)
        assert (vehicle.stats.tx_packets, vehicle.stats.rx_packets) == (1, 1)
        assert vehicle.stats.rx_bytes == gcs.stats.tx_bytes > 0
        assert gcs.stats.parse_errors == vehicle.stats.parse_errors == 0


async def test_udpin_reply_from_on_message_reaches_a_new_peer() -> None:
    async with link_pool() as open_:
        holder: list[Link] = []
        vehicle, gcs = await vehicle_and_gcs(open_, on_message=lambda msg: holder[0].send(heartbeat(custom_mode=6)))
        holder.append(vehicle)
        answered = gcs.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send(heartbeat())  # the very first packet from this peer
        assert (await answered).custom_mode == 6


async def test_sequence_numbers_increase_per_link() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        seqs = []
        for _ in range(3):
            waiter = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
            gcs.send(heartbeat())
            seqs.append((await waiter).get_seq())
        assert seqs == [0, 1, 2]
        assert vehicle.stats.lost_packets == 0


async def test_udpin_sends_only_to_peers_that_spoke() -> None:
    async with link_pool() as open_:
        vehicle, first = await vehicle_and_gcs(open_)
        second = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}", source_system=254)

        spoke = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        first.send(heartbeat())
        await spoke
        only_first = first.wait_for(of_type("HEARTBEAT"), WAIT_S)
        vehicle.send(heartbeat(custom_mode=1))
        assert (await only_first).custom_mode == 1

        spoke = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        second.send(heartbeat())
        await spoke
        assert ports(vehicle.peers) == [first.local_address[1], second.local_address[1]]
        at_first = first.wait_for(of_type("HEARTBEAT"), WAIT_S)
        at_second = second.wait_for(of_type("HEARTBEAT"), WAIT_S)
        vehicle.send(heartbeat(custom_mode=2))
        assert (await at_first).custom_mode == (await at_second).custom_mode == 2
        # the second GCS never saw the frame sent before it spoke
        assert second.stats.rx_packets == 1
        assert first.stats.rx_packets == 2


async def test_add_destination_reaches_a_listener_that_never_spoke() -> None:
    async with link_pool() as open_:
        qgc = await open_("udpin:127.0.0.1:0")
        vehicle = await open_("udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1)
        assert isinstance(vehicle, UdpLink)
        vehicle.add_destination("127.0.0.1", qgc.local_address[1])
        assert vehicle.peers == ()
        assert vehicle.destinations == (("127.0.0.1", qgc.local_address[1]),)

        seen = qgc.wait_for(of_type("HEARTBEAT"), WAIT_S)
        vehicle.send(heartbeat())
        assert (await seen).get_srcSystem() == VEHICLE_SYSTEM

        # once the listener talks back it is also a peer, but still gets one copy per send
        spoke = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        qgc.send(heartbeat())
        await spoke
        assert vehicle.peers == (qgc.local_address,)
        before = vehicle.stats.tx_packets
        vehicle.send(heartbeat())
        assert vehicle.stats.tx_packets == before + 1


async def test_add_destination_validates_its_arguments() -> None:
    async with link_pool() as open_:
        vehicle = await open_("udpin:127.0.0.1:0")
        with pytest.raises(ValueError, match="must be an IP address"):
            vehicle.add_destination("localhost", 14550)
        with pytest.raises(ValueError, match=r"outside 1\.\.65535"):
            vehicle.add_destination("127.0.0.1", 0)
        server = await open_("tcpin:127.0.0.1:0")
        with pytest.raises(LinkError, match="needs a udpin or udpout link"):
            server.add_destination("127.0.0.1", 14550)


async def test_tcp_server_and_clients_round_trip() -> None:
    async with link_pool() as open_:
        server = await open_("tcpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1)
        port = server.local_address[1]
        first = await open_(f"tcp:127.0.0.1:{port}")
        second = await open_(f"tcp:127.0.0.1:{port}", source_system=254)

        at_server = server.wait_for(lambda m: m.get_srcSystem() == 254, WAIT_S)
        second.send(heartbeat())
        await at_server
        assert len(server.peers) == 2

        at_first = first.wait_for(of_type("HEARTBEAT"), WAIT_S)
        at_second = second.wait_for(of_type("HEARTBEAT"), WAIT_S)
        server.send(heartbeat(custom_mode=7))
        assert (await at_first).custom_mode == (await at_second).custom_mode == 7
        assert server.stats.tx_packets == 2

        await first.aclose()
        at_server = server.wait_for(of_type("HEARTBEAT"), WAIT_S)
        second.send(heartbeat())
        await at_server  # by now the server has seen the first client go
        assert server.peers == (second.local_address,)


async def test_tcp_stream_reassembles_split_frames_and_skips_garbage() -> None:
    async with link_pool() as open_:
        server = await open_("tcpin:127.0.0.1:0")
        client = await open_(f"tcp:127.0.0.1:{server.local_address[1]}")
        mav = packer()
        frames = [pack(mav, heartbeat(custom_mode=i)) for i in range(3)]
        stream = frames[0] + b"\x00garbage\x01" + frames[1] + frames[2]
        got: list[int] = []
        with server.subscribe(of_type("HEARTBEAT")) as heartbeats:
            for start in range(0, len(stream), 5):  # 5-byte writes split every frame
                client.send_bytes(stream[start : start + 5])
                await asyncio.sleep(0)
            for _ in frames:
                got.append((await heartbeats.get(WAIT_S)).custom_mode)
        assert got == [0, 1, 2]
        assert server.stats.parse_errors == 1


async def test_bad_datagrams_are_counted_and_later_packets_still_arrive() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        mav = packer()
        good = pack(mav, heartbeat())
        flipped = bytearray(pack(mav, heartbeat(custom_mode=5)))
        flipped[12] ^= 0x10  # a payload bit: the CRC no longer matches
        unknown_id = bytearray(pack(mav, heartbeat()))
        unknown_id[7:10] = (0xFFFFFF).to_bytes(3, "little")  # no such message in the dialect
        bad = [b"\x00\x01random bytes\x02", good[:-4], bytes(flipped), bytes(unknown_id)]
        for datagram in bad:
            gcs.send_bytes(datagram)

        arrived = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send_bytes(pack(mav, heartbeat(custom_mode=9)))
        assert (await arrived).custom_mode == 9
        assert vehicle.stats.parse_errors == len(bad)
        assert vehicle.stats.rx_packets == 1
        assert ports(vehicle.peers) == [gcs.local_address[1]]  # learnt from the valid packet only


async def test_a_peer_sending_only_garbage_is_not_learnt() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        noise = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}")
        noise.send_bytes(b"\x00" * 40)
        arrived = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send(heartbeat())
        await arrived
        assert ports(vehicle.peers) == [gcs.local_address[1]]
        assert vehicle.stats.parse_errors == 1


async def test_random_noise_never_stops_the_reader() -> None:
    rng = random.Random(1234)
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        mav = packer()
        for _ in range(50):
            noise = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            if rng.random() < 0.5:  # noise that starts like a MAVLink 2 frame
                noise = b"\xfd" + noise
            gcs.send_bytes(noise)
        arrived = vehicle.wait_for(lambda m: m.get_srcSystem() == 42, WAIT_S)
        gcs.send_bytes(pack(mav, heartbeat(custom_mode=3)) + b"\x00trailing junk")
        assert (await arrived).custom_mode == 3
        assert vehicle.stats.parse_errors >= 50


async def test_mavlink1_frames_are_accepted() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        frame = pack(packer(), heartbeat(custom_mode=4), mavlink1=True)
        assert frame[0] == mavlink.PROTOCOL_MARKER_V1
        arrived = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send_bytes(frame)
        msg = await arrived
        assert msg.custom_mode == 4
        assert msg.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V1
        assert vehicle.stats.parse_errors == 0


async def test_loss_is_counted_from_sequence_gaps() -> None:
    dropped = {3, 4, 10}
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        mav = packer(system=9, component=1)
        frames = [pack(mav, heartbeat()) for _ in range(20)]
        with vehicle.subscribe(of_type("HEARTBEAT")) as heartbeats:
            for i, frame in enumerate(frames):
                if i not in dropped:
                    gcs.send_bytes(frame)
            for _ in range(20 - len(dropped)):
                await heartbeats.get(WAIT_S)
        stats = vehicle.stats
        assert stats.lost_packets == 3
        assert stats.loss_fraction((9, 1)) == pytest.approx(3 / 20)
        assert stats.loss_fraction() == pytest.approx(3 / 20)
        assert stats.sources[(9, 1)].received == 17


def test_loss_wraps_sequence_numbers_modulo_256() -> None:
    stats = LinkStats(clock=lambda: 0.0)
    mav = packer(system=3, component=1)
    mav.seq = 250
    for i in range(12):  # sequence numbers 250..255, 0..5
        msg = heartbeat()
        msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        if i in (4, 7):  # drop 254 and 1
            continue
        stats.record(msg, msg.get_header())
    assert stats.sources[(3, 1)].last_seq == 5
    assert stats.lost_packets == 2
    assert stats.loss_fraction((8, 8)) == 0.0


async def test_heartbeat_age_uses_the_injected_clock() -> None:
    now = [100.0]
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_, clock=lambda: now[0])
        assert vehicle.stats.heartbeat_age_s(GCS_SYSTEM, GCS_COMPONENT) == math.inf
        arrived = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send(heartbeat(custom_mode=11))
        await arrived
        now[0] = 103.5
        assert vehicle.stats.heartbeat_age_s(GCS_SYSTEM, GCS_COMPONENT) == pytest.approx(3.5)
        stamp, msg = vehicle.stats.last_heartbeat[(GCS_SYSTEM, GCS_COMPONENT)]
        assert (stamp, msg.custom_mode) == (100.0, 11)


async def test_a_failing_on_message_does_not_stop_the_reader() -> None:
    handled: list[int] = []

    def on_message(msg: mavlink.MAVLink_message) -> None:
        if msg.custom_mode == 0:
            raise RuntimeError("handler bug")
        handled.append(msg.custom_mode)

    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_, on_message=on_message)
        with vehicle.subscribe(of_type("HEARTBEAT")) as heartbeats:
            for mode in (0, 1, 2):
                gcs.send(heartbeat(custom_mode=mode))
            modes = [(await heartbeats.get(WAIT_S)).custom_mode for _ in range(3)]
        assert modes == [0, 1, 2]  # waiters still see the message the handler choked on
        assert handled == [1, 2]
        assert vehicle.stats.callback_errors == 1


async def test_wait_for_times_out_and_unregisters() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        loop = asyncio.get_running_loop()
        start = loop.time()
        waiter = vehicle.wait_for(of_type("COMMAND_ACK"), 0.1)
        gcs.send(heartbeat())
        with pytest.raises(LinkTimeout) as info:
            await waiter
        assert isinstance(info.value, asyncio.TimeoutError)
        assert 0.09 <= loop.time() - start < 0.5
        await asyncio.sleep(0)
        assert not vehicle._matchers


async def test_wait_for_catches_a_reply_sent_before_the_await() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        waiter = gcs.wait_for(of_type("HEARTBEAT"), WAIT_S)
        vehicle.add_destination("127.0.0.1", gcs.local_address[1])
        vehicle.send(heartbeat(custom_mode=8))
        await asyncio.sleep(0.05)  # the reply is in before anybody awaits it
        assert waiter.done()
        assert (await waiter).custom_mode == 8


async def test_predicate_errors_reach_the_waiting_caller() -> None:
    def broken(msg: mavlink.MAVLink_message) -> bool:
        raise KeyError("predicate bug")

    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        waiter = vehicle.wait_for(broken, WAIT_S)
        gcs.send(heartbeat())
        with pytest.raises(KeyError):
            await waiter


async def test_close_fails_waiters_and_later_sends() -> None:
    async with link_pool() as open_:
        vehicle, _ = await vehicle_and_gcs(open_)
        waiter = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        subscription = vehicle.subscribe(of_type("HEARTBEAT"))
        vehicle.close()
        with pytest.raises(LinkClosed):
            await waiter
        with pytest.raises(LinkClosed):
            await subscription.get(WAIT_S)
        with pytest.raises(LinkClosed):
            vehicle.send(heartbeat())
        with pytest.raises(LinkClosed):
            vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        await vehicle.wait_closed()


async def test_socket_errors_are_counted_not_raised() -> None:
    async with link_pool() as open_:
        vehicle = await open_("udpin:127.0.0.1:0")
        vehicle.add_destination("::1", 9)  # an IPv6 destination on an IPv4 socket
        vehicle.send(heartbeat())
        assert vehicle.stats.send_errors == 1
        assert vehicle.stats.tx_packets == 0

        server = await open_("tcpin:127.0.0.1:0")
        client = await open_(f"tcp:127.0.0.1:{server.local_address[1]}")
        await server.aclose()
        await eventually(lambda: not client.peers)  # the client saw the server hang up
        client.send(heartbeat())
        assert client.stats.send_errors == 1


async def test_a_client_that_stops_reading_makes_frames_drop_not_pile_up() -> None:
    async with link_pool() as open_:
        server = await open_("tcpin:127.0.0.1:0")
        _, writer = await asyncio.open_connection("127.0.0.1", server.local_address[1])  # never reads
        try:
            await eventually(lambda: bool(server.peers))
            chunk = bytes(60_000)
            for _ in range(500):  # 30 MB, far beyond the socket buffers
                server.send_bytes(chunk)
            assert server.stats.send_errors > 0
            assert isinstance(server, TcpLink)
            (connection,) = server._connections
            assert connection.transport is not None
            assert connection.transport.get_write_buffer_size() <= 64 * 1024 + len(chunk)
        finally:
            writer.close()


async def test_open_errors_name_the_connection() -> None:
    async with link_pool() as open_:
        taken = await open_("udpin:127.0.0.1:0")
        port = taken.local_address[1]
        with pytest.raises(LinkOpenError, match=f"udpin:127.0.0.1:{port}"):
            await open_(f"udpin:127.0.0.1:{port}")
        server = await open_("tcpin:127.0.0.1:0")
        free_port = server.local_address[1]
        await server.aclose()
        with pytest.raises(LinkOpenError, match=f"tcp:127.0.0.1:{free_port}"):
            await open_(f"tcp:127.0.0.1:{free_port}")
        with pytest.raises(ValueError, match="source_system"):
            await open_("udpin:127.0.0.1:0", source_system=0)


# ----- source binding (issue 20) -----
async def test_a_udpout_link_hears_only_the_address_it_sends_to() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        impostor = await open_("udpin:127.0.0.2:0", source_system=VEHICLE_SYSTEM, source_component=1)
        assert isinstance(impostor, UdpLink)
        impostor.add_destination("127.0.0.1", gcs.local_address[1])
        for _ in range(50):
            impostor.send(heartbeat(custom_mode=66))
        real = gcs.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send(heartbeat())  # makes the vehicle a peer ...
        await eventually(lambda: bool(vehicle.peers))
        vehicle.send(heartbeat(custom_mode=1))  # ... that answers
        assert (await real).custom_mode == 1
        await asyncio.sleep(0.05)
        assert gcs.stats.rx_packets == 1  # the kernel dropped all 50 from the other address


async def test_a_udpout_link_takes_no_second_destination() -> None:
    async with link_pool() as open_:
        _, gcs = await vehicle_and_gcs(open_)
        with pytest.raises(LinkError, match="connected to its one address"):
            gcs.add_destination("127.0.0.1", 14550)


async def test_bound_udpin_drops_known_ids_from_another_address_and_counts_them() -> None:
    received: list[mavlink.MAVLink_message] = []
    async with link_pool() as open_:
        gcs = await open_("udpin:127.0.0.1:0", bind_sources=True, on_message=received.append)
        real = await open_(f"udpout:127.0.0.1:{gcs.local_address[1]}", source_system=1, source_component=1)
        impostor = await open_(f"udpout:127.0.0.1:{gcs.local_address[1]}", source_system=1, source_component=1)
        other = await open_(f"udpout:127.0.0.1:{gcs.local_address[1]}", source_system=2, source_component=1)
        heard = gcs.wait_for(of_type("HEARTBEAT"), WAIT_S)
        real.send(heartbeat(custom_mode=1))
        await heard
        for _ in range(30):
            impostor.send(heartbeat(custom_mode=66))
        other.send(heartbeat(custom_mode=2))  # another vehicle behind the same link is welcome
        await eventually(lambda: gcs.stats.foreign_drops == 30 and len(received) == 2)
        assert [m.custom_mode for m in received] == [1, 2]
        assert gcs.bound_sources == {(1, 1): real.local_address, (2, 1): other.local_address}
        assert set(gcs.peers) == {real.local_address, other.local_address}  # the impostor is not answered
        assert gcs.stats.rx_packets == 2


async def test_unbound_udpin_answers_whoever_sends_as_the_firmware_does() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await vehicle_and_gcs(open_)
        second = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}")  # same ids as the first GCS
        gcs.send(heartbeat())
        second.send(heartbeat())
        await eventually(lambda: vehicle.stats.rx_packets == 2)
        assert vehicle.stats.foreign_drops == 0 and len(vehicle.peers) == 2


async def test_bound_tcpin_binds_ids_to_their_connection() -> None:
    async with link_pool() as open_:
        server = await open_("tcpin:127.0.0.1:0", bind_sources=True)
        port = server.local_address[1]
        real = await open_(f"tcp:127.0.0.1:{port}", source_system=1, source_component=1)
        impostor = await open_(f"tcp:127.0.0.1:{port}", source_system=1, source_component=1)
        heard = server.wait_for(of_type("HEARTBEAT"), WAIT_S)
        real.send(heartbeat(custom_mode=1))
        assert (await heard).custom_mode == 1
        impostor.send(heartbeat(custom_mode=66))
        await eventually(lambda: server.stats.foreign_drops == 1)
        heard = server.wait_for(of_type("HEARTBEAT"), WAIT_S)
        real.send(heartbeat(custom_mode=3))
        assert (await heard).custom_mode == 3
        await real.aclose()  # once its connection is gone, the vehicle may come back on another
        await eventually(lambda: len(server.peers) == 1)
        heard = server.wait_for(of_type("HEARTBEAT"), WAIT_S)
        impostor.send(heartbeat(custom_mode=4))
        assert (await heard).custom_mode == 4


async def test_foreign_frames_are_reported_once_in_a_while_not_per_packet(caplog) -> None:
    clock_s = [0.0]
    async with link_pool() as open_:
        gcs = await open_("udpin:127.0.0.1:0", bind_sources=True, clock=lambda: clock_s[0])
        real = await open_(f"udpout:127.0.0.1:{gcs.local_address[1]}", source_system=1, source_component=1)
        impostor = await open_(f"udpout:127.0.0.1:{gcs.local_address[1]}", source_system=1, source_component=1)
        real.send(heartbeat())
        await eventually(lambda: gcs.stats.rx_packets == 1)
        with caplog.at_level("WARNING", logger="protocol.link"):
            for second in range(12):  # 12 s of 20 frames a second
                clock_s[0] = float(second)
                for _ in range(20):
                    impostor.send(heartbeat())
                await eventually(lambda: gcs.stats.foreign_drops == 20 * (second + 1))
        reports = [r.getMessage() for r in caplog.records if "from another address" in r.getMessage()]
        # at 0 s (the first), then at 5 s and 10 s (everything since the last report)
        assert len(reports) == 3
        assert "dropped 1 frames" in reports[0] and "dropped 100 frames" in reports[1] and "in the last 5 s" in reports[1]


async def test_corked_frames_leave_packed_within_the_datagram_limit_and_arrive_each_decoded() -> None:
    import socket

    from protocol.link import MAX_DATAGRAM_BYTES

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.setblocking(False)
    received: list[mavlink.MAVLink_message] = []
    try:
        async with link_pool() as open_:
            sender = await open_(f"udpout:127.0.0.1:{listener.getsockname()[1]}")
            assert isinstance(sender, UdpLink)
            sender.cork()
            for i in range(100):
                sender.send(heartbeat(custom_mode=i))  # 21 bytes each: 2100 bytes, two datagrams
            sender.uncork()
            await asyncio.sleep(0.05)
            datagrams = []
            with pytest.raises(BlockingIOError):
                while True:
                    datagrams.append(listener.recv(65536))
            assert [len(d) for d in datagrams] == [MAX_DATAGRAM_BYTES // 21 * 21, (100 - MAX_DATAGRAM_BYTES // 21) * 21]
            assert sender.stats.tx_packets == 100 and sender.stats.tx_bytes == 2100
            sender.send(heartbeat(custom_mode=100))  # uncorked: at once, alone
            await asyncio.sleep(0.05)
            assert len(listener.recv(65536)) == 21

            # A link takes a packed datagram frame by frame, bound senders checked on each.
            gcs = await open_("udpin:127.0.0.1:0", bind_sources=True, on_message=received.append)
            target = ("127.0.0.1", gcs.local_address[1])
            listener.sendto(b"".join(pack(packer(system=s, component=1), heartbeat(custom_mode=s)) for s in (1, 2, 3)),
                            target)
            await eventually(lambda: len(received) == 3)
            assert [m.get_srcSystem() for m in received] == [1, 2, 3] and gcs.stats.parse_errors == 0
            impostor = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            impostor.bind(("127.0.0.1", 0))
            impostor.sendto(pack(packer(system=2, component=1), heartbeat()) +
                            pack(packer(system=4, component=1), heartbeat()), target)
            await eventually(lambda: len(received) == 4)
            assert received[-1].get_srcSystem() == 4 and gcs.stats.foreign_drops == 1
            assert gcs.foreign_sources == {(2, 1): impostor.getsockname()}  # who claimed a bound id, for the error
            impostor.close()
            # A datagram that is no sequence of whole frames goes to the byte-wise parser: what it holds is read.
            listener.sendto(b"\x00garbage" + pack(packer(system=5, component=1), heartbeat()), target)
            await eventually(lambda: len(received) == 5)
            assert received[-1].get_srcSystem() == 5
    finally:
        listener.close()
