"""Frames taken raw (:meth:`protocol.link.Link.take_raw`): the same statistics, taps, bindings and
peers as decoding them, only handed over as bytes."""
import random
import socket

import pytest

from protocol.dialect import mavlink
from protocol.link import Link, UdpLink
from protocol.signing import SigningConfig, enable_signing
from tests.protocol.helpers import eventually, heartbeat, link_pool

LPN = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
RAW_IDS = (LPN, ATTITUDE)
KEY = bytes(range(32))
HOME = ("127.0.0.9", 5000)  # the address every vehicle of the random traffic is bound to
ELSEWHERE = ("127.0.0.9", 5001)  # an impostor using the same ids


def position(i: int) -> mavlink.MAVLink_local_position_ned_message:
    return mavlink.MAVLink_local_position_ned_message(i * 50, 0.5 * i, -1.25, -10.0 - i, 0.1, 0.0, -0.2)


def attitude(i: int) -> mavlink.MAVLink_attitude_message:
    return mavlink.MAVLink_attitude_message(i * 50, 0.01, -0.02, 0.5 + i, 0.0, 0.0, 0.1)


def status() -> mavlink.MAVLink_sys_status_message:
    return mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)


def pack(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def corrupt(frame: bytes) -> bytes:
    """The frame with its last CRC byte flipped."""
    return frame[:-1] + bytes((frame[-1] ^ 0xFF,))


def random_traffic(seed: int) -> list[tuple[bytes, tuple[str, int]]]:
    """Datagrams from a few vehicles behind one address and an impostor: packed several frames to a
    datagram or alone, with lost frames, bad CRCs, signed frames, MAVLink 1, garbage and a truncated tail."""
    rng = random.Random(seed)
    vehicles = {system: mavlink.MAVLink(None, srcSystem=system, srcComponent=1) for system in (1, 2, 3)}
    signer = mavlink.MAVLink(None, srcSystem=4, srcComponent=1)
    enable_signing(signer, KEY)
    impostor = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    datagrams = []
    for i in range(120):
        frames = []
        for _ in range(rng.randint(1, 6)):
            mav = vehicles[rng.choice((1, 2, 3))]
            kind = rng.random()
            msg = position(i) if kind < 0.5 else attitude(i) if kind < 0.75 else heartbeat() if kind < 0.85 else status()
            frame = pack(mav, msg)
            if rng.random() < 0.1:
                continue  # lost: a sequence gap
            if rng.random() < 0.05:
                frame = corrupt(frame)
            frames.append(frame)
        if rng.random() < 0.1:
            frames.append(pack(signer, position(i)))
        if rng.random() < 0.05:
            frames.append(position(i).pack(vehicles[1], force_mavlink1=True))
        data = b"".join(frames)
        if rng.random() < 0.05:
            data += b"\xfd\x1c\x00"  # a truncated tail: the datagram goes to the byte-wise parser
        if rng.random() < 0.03:
            data = bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
        datagrams.append((data, HOME))
        if rng.random() < 0.1:
            datagrams.append((pack(impostor, position(i)), ELSEWHERE))
    return datagrams


class Recorder:
    """Everything a link delivers: decoded messages, raw frames with their origin, and its tap."""

    def __init__(self) -> None:
        self.messages: list[mavlink.MAVLink_message] = []
        self.raw: list[tuple[bytes, object]] = []
        self.tapped: list[tuple[str, bytes]] = []

    def on_raw(self, frames: list[bytes], origin: object) -> None:
        self.raw.extend((frame, origin) for frame in frames)

    def tap(self, direction: str, frame: bytes) -> None:
        self.tapped.append((direction, bytes(frame)))


def stats_of(link: Link) -> dict[str, object]:
    stats = link.stats
    return {name: getattr(stats, name) for name in ("rx_packets", "rx_bytes", "parse_errors", "signing_rejects",
                                                   "callback_errors", "foreign_drops")} | {
        "sources": {key: (s.received, s.lost, s.last_seq) for key, s in stats.sources.items()},
        "heartbeats": {key: msg.get_msgbuf() for key, (_, msg) in stats.last_heartbeat.items()},
        "bound": link.bound_sources, "foreign": dict(link.foreign_sources), "peers": link.peers,
    }


@pytest.mark.parametrize("seed", range(6))
async def test_raw_frames_change_no_statistic_tap_binding_or_peer(seed: int) -> None:
    traffic = random_traffic(seed)
    async with link_pool() as open_:
        plain, raw = Recorder(), Recorder()
        decoding = await open_("udpin:127.0.0.1:0", bind_sources=True, on_message=plain.messages.append,
                               packet_tap=plain.tap)
        taking = await open_("udpin:127.0.0.1:0", bind_sources=True, on_message=raw.messages.append,
                             packet_tap=raw.tap)
        assert taking.take_raw(RAW_IDS, raw.on_raw)
        assert isinstance(decoding, UdpLink) and isinstance(taking, UdpLink)
        for data, origin in traffic:
            decoding.datagram_received(data, origin)
            taking.datagram_received(data, origin)
        assert stats_of(taking) == stats_of(decoding)
        assert raw.tapped == plain.tapped
        assert raw.raw, "the traffic holds raw frames"
        assert all(origin == HOME for _, origin in raw.raw)
        assert all(frame[0] == mavlink.PROTOCOL_MARKER_V2 and not frame[2] for frame, _ in raw.raw)
        # What went raw is what was decoded before, no more and no less; the rest is delivered as ever.
        handed = [taking.decode_raw(frame) for frame, _ in raw.raw]
        assert all(msg is not None and msg.get_msgId() in RAW_IDS for msg in handed)
        taken_raw = [bytes(m.get_msgbuf()) for m in handed]
        before = [bytes(m.get_msgbuf()) for m in plain.messages]
        assert [frame for frame in before if frame in set(taken_raw)] == taken_raw
        assert [frame for frame in before if frame not in set(taken_raw)] == [bytes(m.get_msgbuf()) for m in raw.messages]


async def test_raw_frames_of_a_datagram_arrive_together_in_order_and_others_are_decoded() -> None:
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    frames = [pack(mav, position(1)), pack(mav, heartbeat()), pack(mav, attitude(1)), pack(mav, position(2))]
    calls: list[tuple[list[bytes], object]] = []
    decoded: list[mavlink.MAVLink_message] = []
    async with link_pool() as open_:
        link = await open_("udpin:127.0.0.1:0", on_message=decoded.append)
        assert link.take_raw(RAW_IDS, lambda raw, origin: calls.append((raw, origin)))
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sender.bind(("127.0.0.1", 0))
        try:
            sender.sendto(b"".join(frames), ("127.0.0.1", link.local_address[1]))
            await eventually(lambda: len(calls) == 1)
            assert calls == [([frames[0], frames[2], frames[3]], sender.getsockname())]
            assert [m.get_type() for m in decoded] == ["HEARTBEAT"]
            assert link.peers == (sender.getsockname(),)  # a peer learnt from raw frames is answered
            assert link.stats.rx_packets == 4 and link.stats.sources[(7, 1)].lost == 0
        finally:
            sender.close()


async def test_a_bad_crc_is_decoded_and_counted_not_handed_raw() -> None:
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    calls: list[list[bytes]] = []
    async with link_pool() as open_:
        link = await open_("udpin:127.0.0.1:0")
        assert isinstance(link, UdpLink)
        link.take_raw(RAW_IDS, lambda raw, _origin: calls.append(raw))
        link.datagram_received(corrupt(pack(mav, position(1))), HOME)
        assert calls == [] and link.stats.parse_errors == 1 and link.stats.rx_packets == 0


async def test_a_failing_raw_receiver_is_counted_and_the_reader_carries_on() -> None:
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    decoded: list[mavlink.MAVLink_message] = []

    def fail(_raw: list[bytes], _origin: object) -> None:
        raise RuntimeError("boom")

    async with link_pool() as open_:
        link = await open_("udpin:127.0.0.1:0", on_message=decoded.append)
        assert isinstance(link, UdpLink)
        link.take_raw([LPN], fail)
        link.datagram_received(pack(mav, position(1)) + pack(mav, heartbeat()), HOME)
        assert link.stats.callback_errors == 1 and [m.get_type() for m in decoded] == ["HEARTBEAT"]


async def test_a_none_receiver_restores_decoding() -> None:
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    decoded: list[mavlink.MAVLink_message] = []
    async with link_pool() as open_:
        link = await open_("udpin:127.0.0.1:0", on_message=decoded.append)
        assert isinstance(link, UdpLink)
        link.take_raw(RAW_IDS, lambda raw, origin: None)
        assert not link.take_raw(RAW_IDS, None)
        link.datagram_received(pack(mav, position(3)), HOME)
        assert [m.get_type() for m in decoded] == ["LOCAL_POSITION_NED"]


async def test_signing_and_tcp_links_keep_decoding() -> None:
    signer = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    enable_signing(signer, KEY)
    decoded: list[mavlink.MAVLink_message] = []
    async with link_pool() as open_:
        signing = await open_("udpin:127.0.0.1:0", signing=SigningConfig(key=KEY), on_message=decoded.append)
        assert isinstance(signing, UdpLink)
        assert not signing.take_raw(RAW_IDS, lambda raw, origin: pytest.fail("a signing link handed frames raw"))
        signing.datagram_received(pack(signer, position(4)), HOME)
        assert [m.get_type() for m in decoded] == ["LOCAL_POSITION_NED"]
        server = await open_("tcpin:127.0.0.1:0")
        assert not server.take_raw(RAW_IDS, lambda raw, origin: None)


async def test_unknown_ids_and_heartbeat_cannot_be_taken_raw() -> None:
    async with link_pool() as open_:
        link = await open_("udpin:127.0.0.1:0")
        with pytest.raises(ValueError, match="cannot take message id 0"):
            link.take_raw([mavlink.MAVLINK_MSG_ID_HEARTBEAT], lambda raw, origin: None)
        with pytest.raises(ValueError, match="cannot take message id 65000"):
            link.take_raw([65000], lambda raw, origin: None)


async def test_decode_raw_gives_pymavlinks_message_or_none() -> None:
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    frame = pack(mav, position(5))
    async with link_pool() as open_:
        link = await open_("udpin:127.0.0.1:0")
        msg = link.decode_raw(frame)
        assert msg is not None and msg.to_dict() == mavlink.MAVLink(None).decode(bytearray(frame)).to_dict()
        assert link.decode_raw(corrupt(frame)) is None
