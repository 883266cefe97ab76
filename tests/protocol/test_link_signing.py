"""Signed links (``open_link(..., signing=SigningConfig)``): what passes, what is dropped and counted."""
import pytest

from protocol import signing as signing_module
from protocol.dialect import mavlink
from protocol.link import Link
from protocol.signing import (READ_ONLY_MESSAGES, SigningConfig, SigningMAVLink, enable_signing,
                              share_replay_window)
from tests.protocol.helpers import GCS_COMPONENT, GCS_SYSTEM, VEHICLE_SYSTEM, eventually, heartbeat, link_pool, of_type

WAIT_S = 1.0
KEY = bytes(range(32))
OTHER_KEY = bytes(32)
VEHICLE_SIGNING = SigningConfig(key=KEY, allow_unsigned=READ_ONLY_MESSAGES)
GCS_SIGNING = SigningConfig(key=KEY, link_id=3)


def arm() -> mavlink.MAVLink_command_long_message:
    return mavlink.MAVLink_command_long_message(VEHICLE_SYSTEM, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                1, 0, 0, 0, 0, 0, 0)


def packer(key: bytes | None, system: int = GCS_SYSTEM) -> SigningMAVLink:
    """An independent encoder (the GCS's ids), signing with ``key`` if one is given."""
    mav = SigningMAVLink(None, srcSystem=system, srcComponent=GCS_COMPONENT)
    if key is not None:
        enable_signing(mav, key, link_id=3)
    return mav


def pack(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def is_signed(frame: bytes) -> bool:
    return bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)


async def signed_pair(open_, **vehicle_kwargs) -> tuple[Link, Link]:
    vehicle = await open_("udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1,
                          signing=VEHICLE_SIGNING, **vehicle_kwargs)
    gcs = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}", signing=GCS_SIGNING)
    return vehicle, gcs


async def flush(receiver: Link, sender: Link) -> None:
    """Send an unsigned HEARTBEAT (always accepted by a vehicle) and wait for it: what was sent before is handled."""
    arrived = receiver.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 99, WAIT_S)
    sender.send_bytes(pack(packer(None, system=77), heartbeat(custom_mode=99)))
    await arrived


async def test_a_signed_pair_talks_both_ways_and_signs_every_frame() -> None:
    sent: list[bytes] = []
    async with link_pool() as open_:
        vehicle, gcs = await signed_pair(open_, packet_tap=lambda direction, frame: sent.append(frame))
        assert isinstance(vehicle.mav, SigningMAVLink)
        at_vehicle = vehicle.wait_for(of_type("COMMAND_LONG"), WAIT_S)
        gcs.send(arm())
        assert (await at_vehicle).command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
        at_gcs = gcs.wait_for(of_type("HEARTBEAT"), WAIT_S)
        vehicle.send(heartbeat(custom_mode=4))
        assert (await at_gcs).custom_mode == 4
        assert [is_signed(frame) for frame in sent] == [True, True]  # rx (the command) and tx (the heartbeat)
        assert vehicle.stats.signing_rejects == gcs.stats.signing_rejects == 0
        assert vehicle.mav.signing.goodsig_count == 1


async def test_unsigned_and_wrongly_signed_frames_are_dropped_and_counted() -> None:
    received: list[mavlink.MAVLink_message] = []
    tapped: list[bytes] = []
    async with link_pool() as open_:
        vehicle, gcs = await signed_pair(open_, on_message=received.append,
                                         packet_tap=lambda direction, frame: tapped.append(frame))
        intruder = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}")
        unsigned, wrong_key = packer(None), packer(OTHER_KEY)
        intruder.send_bytes(pack(unsigned, arm()))  # one frame per datagram: the UDP fast path
        intruder.send_bytes(pack(wrong_key, arm()))
        intruder.send_bytes(pack(unsigned, arm()) + pack(wrong_key, arm()))  # two frames: the byte-wise parser
        await flush(vehicle, gcs)
        assert vehicle.stats.signing_rejects == 4
        assert vehicle.stats.parse_errors == 0
        assert [m.get_type() for m in received] == ["HEARTBEAT"]
        assert len(tapped) == 1  # dropped frames are not tapped either
        assert intruder.local_address not in vehicle.peers  # nor learnt as a peer


async def test_allow_listed_messages_pass_unsigned_and_nothing_else_does() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await signed_pair(open_)
        mav = packer(None)
        with vehicle.subscribe(lambda m: True) as inbox:
            for msg in (mavlink.MAVLink_param_request_read_message(VEHICLE_SYSTEM, 1, b"MPC_XY_VEL_MAX", -1),
                        mavlink.MAVLink_param_set_message(VEHICLE_SYSTEM, 1, b"MPC_XY_VEL_MAX", 3.0,
                                                          mavlink.MAV_PARAM_TYPE_REAL32),
                        mavlink.MAVLink_set_mode_message(VEHICLE_SYSTEM, 1, 6),
                        heartbeat()):
                gcs.send_bytes(pack(mav, msg))
            assert (await inbox.get(WAIT_S)).get_type() == "PARAM_REQUEST_READ"
            assert (await inbox.get(WAIT_S)).get_type() == "HEARTBEAT"
        assert vehicle.stats.signing_rejects == 2


async def test_a_keyed_gcs_accepts_nothing_unsigned() -> None:
    async with link_pool() as open_:
        vehicle = await open_("udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1)
        gcs = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}", signing=GCS_SIGNING)
        at_vehicle = vehicle.wait_for(of_type("HEARTBEAT"), WAIT_S)
        gcs.send(heartbeat())
        await at_vehicle  # an unkeyed link reads signed frames: it just does not check them
        vehicle.send(heartbeat(custom_mode=1))
        vehicle.send(heartbeat(custom_mode=2))
        await eventually(lambda: gcs.stats.signing_rejects == 2)
        assert gcs.stats.rx_packets == 0 and gcs.stats.parse_errors == 0


async def test_a_replayed_frame_is_rejected_and_fresh_ones_still_pass() -> None:
    captured: list[bytes] = []
    async with link_pool() as open_:
        vehicle, gcs = await signed_pair(open_)
        gcs.packet_tap = lambda direction, frame: captured.append(frame)
        with vehicle.subscribe(of_type("COMMAND_LONG")) as commands:
            gcs.send(arm())
            await commands.get(WAIT_S)
            gcs.send_bytes(captured[0])  # the same bytes again: an old timestamp
            await flush(vehicle, gcs)
            assert vehicle.stats.signing_rejects == 1
            gcs.send(arm())
            await commands.get(WAIT_S)
            assert not commands._items
        assert vehicle.stats.signing_rejects == 1


async def test_a_forged_far_future_timestamp_does_not_lock_out_the_real_stream() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await signed_pair(open_)
        forger = packer(OTHER_KEY)
        forger.signing.timestamp = gcs.mav.signing.timestamp + 10**10  # a day ahead, same stream ids
        with vehicle.subscribe(of_type("COMMAND_LONG")) as commands:
            gcs.send(arm())
            await commands.get(WAIT_S)
            gcs.send_bytes(pack(forger, arm()))
            gcs.send(arm())
            await commands.get(WAIT_S)
        assert vehicle.stats.signing_rejects == 1


async def test_tcp_links_check_signatures_too() -> None:
    async with link_pool() as open_:
        server = await open_("tcpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1,
                             signing=VEHICLE_SIGNING)
        client = await open_(f"tcp:127.0.0.1:{server.local_address[1]}", signing=GCS_SIGNING)
        with server.subscribe(of_type("COMMAND_LONG")) as commands:
            client.send_bytes(pack(packer(None), arm()))
            client.send(arm())
            await commands.get(WAIT_S)
        assert server.stats.signing_rejects == 1


async def test_links_of_one_vehicle_can_share_one_replay_window() -> None:
    captured: list[bytes] = []
    async with link_pool() as open_:
        udp = await open_("udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1,
                          signing=VEHICLE_SIGNING)
        tcp = await open_("udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1,
                          signing=VEHICLE_SIGNING)
        share_replay_window(udp.mav, tcp.mav)
        gcs = await open_(f"udpout:127.0.0.1:{udp.local_address[1]}", signing=GCS_SIGNING,
                          packet_tap=lambda direction, frame: captured.append(frame))
        at_udp = udp.wait_for(of_type("COMMAND_LONG"), WAIT_S)
        gcs.send(arm())
        await at_udp
        other = await open_(f"udpout:127.0.0.1:{tcp.local_address[1]}")
        other.send_bytes(captured[0])  # the frame the first link accepted, replayed to the second
        await flush(tcp, other)
        assert tcp.stats.signing_rejects == 1


async def test_without_a_key_nothing_changes() -> None:
    sent: list[bytes] = []
    async with link_pool() as open_:
        vehicle = await open_("udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=1)
        gcs = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}",
                          packet_tap=lambda direction, frame: sent.append(frame))
        with vehicle.subscribe(of_type("COMMAND_LONG")) as commands:
            gcs.send(arm())
            gcs.send_bytes(pack(packer(OTHER_KEY), arm()))  # signed frames are read, unchecked
            await commands.get(WAIT_S)
            await commands.get(WAIT_S)
        assert [is_signed(frame) for frame in sent] == [False, True]
        assert vehicle.stats.signing_rejects == 0 and vehicle.mav.signing.secret_key is None


def test_signing_timestamps_keep_up_with_the_wall_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """A sender keyed two minutes ago (and quiet since) must still open a new stream at a fresh receiver."""
    now = signing_module.time.time()
    monkeypatch.setattr(signing_module.time, "time", lambda: now - 120.0)
    old_sender, plain_sender = packer(KEY), mavlink.MAVLink(None, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
    enable_signing(plain_sender, KEY, link_id=3)
    monkeypatch.setattr(signing_module.time, "time", lambda: now)
    receiver = SigningMAVLink(None, srcSystem=VEHICLE_SYSTEM, srcComponent=1)
    enable_signing(receiver, KEY)
    frame = pack(old_sender, arm())
    assert receiver.parse_buffer(frame)[0].get_type() == "COMMAND_LONG"
    plain = SigningMAVLink(None, srcSystem=VEHICLE_SYSTEM, srcComponent=1)
    enable_signing(plain, KEY)
    plain.robust_parsing = True
    # pymavlink's own state would have kept the two-minute-old timestamp: a stale new stream.
    assert plain.parse_buffer(pack(plain_sender, arm()))[0].get_type() == "BAD_DATA"


def test_signing_config_checks_its_fields_and_hides_the_key() -> None:
    assert KEY.hex() not in repr(GCS_SIGNING) and str(list(KEY)) not in repr(GCS_SIGNING)
    with pytest.raises(ValueError, match="32 bytes"):
        SigningConfig(key=b"short")
    with pytest.raises(ValueError, match="link_id"):
        SigningConfig(key=KEY, link_id=256)
