"""MAVLink 2 signing: keys, acceptance rules, replay protection, the forged-timestamp fix."""
import hashlib

import pytest

from protocol.dialect import mavlink as M
from protocol.signing import (READ_ONLY_MESSAGES, SigningKeyError, SigningMAVLink, enable_signing,
                              parse_signing_key)

KEY = bytes(range(32))


def codec(system: int, key: bytes | None = KEY, allow=READ_ONLY_MESSAGES) -> SigningMAVLink:
    mav = SigningMAVLink(None, srcSystem=system, srcComponent=1)
    mav.robust_parsing = True
    if key is not None:
        enable_signing(mav, key, allow_unsigned=allow)
    return mav


def arm(sender) -> bytes:
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(sender)


def accepted(receiver, frame: bytes) -> bool:
    return all(msg.get_msgId() >= 0 for msg in receiver.parse_buffer(frame) or [])


def test_key_forms(tmp_path):
    assert parse_signing_key(KEY.hex()) == KEY
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    (tmp_path / "raw").write_bytes(KEY)
    assert parse_signing_key(str(tmp_path / "hex")) == KEY
    assert parse_signing_key(str(tmp_path / "raw")) == KEY
    assert parse_signing_key("correct horse") == hashlib.sha256(b"correct horse").digest()
    (tmp_path / "bad").write_bytes(b"\xff" * 5)
    with pytest.raises(SigningKeyError, match="bad"):
        parse_signing_key(str(tmp_path / "bad"))
    with pytest.raises(SigningKeyError):
        parse_signing_key("  ")


def test_signed_command_accepted_unsigned_and_wrong_key_rejected():
    vehicle = codec(1)
    assert accepted(vehicle, arm(codec(255)))
    assert not accepted(vehicle, arm(codec(254, key=None)))
    assert not accepted(vehicle, arm(codec(253, key=bytes(32))))
    assert vehicle.signing.reject_count == 2


def test_read_only_messages_pass_unsigned():
    vehicle = codec(1)
    heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    assert accepted(vehicle, heartbeat.pack(codec(255, key=None)))


def test_replayed_packet_rejected():
    vehicle, gcs = codec(1), codec(255)
    frame = arm(gcs)
    assert accepted(vehicle, frame)
    assert not accepted(vehicle, frame)
    assert accepted(vehicle, arm(gcs))  # the next genuine packet is fresh


def test_forged_future_timestamp_does_not_lock_out_the_real_stream():
    vehicle, gcs = codec(1), codec(255)
    assert accepted(vehicle, arm(gcs))
    forger = codec(255, key=bytes(32))  # same ids, wrong key
    forger.signing.timestamp = gcs.signing.timestamp + 10**9
    assert not accepted(vehicle, arm(forger))
    assert accepted(vehicle, arm(gcs))


def test_plain_pymavlink_is_locked_out_by_the_forgery():
    """Why SigningMAVLink exists: pymavlink records the timestamp before checking the signature."""
    vehicle = M.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle.robust_parsing = True
    enable_signing(vehicle, KEY)
    gcs = codec(255)
    assert accepted(vehicle, arm(gcs))
    forger = codec(255, key=bytes(32))
    forger.signing.timestamp = gcs.signing.timestamp + 10**9
    accepted(vehicle, arm(forger))
    assert not accepted(vehicle, arm(gcs))


def test_key_typos_are_errors_not_passphrases(tmp_path):
    with pytest.raises(SigningKeyError, match="64 digits, this one has 63") as info:
        parse_signing_key(KEY.hex()[:-1])
    assert KEY.hex()[:-1] not in str(info.value)  # the key is never repeated
    for missing in ("/etc/no-such.key", "fleet.key", "~/formation/key"):
        with pytest.raises(SigningKeyError, match="no such key file"):
            parse_signing_key(missing)
    (tmp_path / "fleet.key").write_text(KEY.hex())
    assert parse_signing_key(str(tmp_path / "fleet.key")) == KEY
    assert parse_signing_key("deadbeef") == hashlib.sha256(b"deadbeef").digest()  # short hex: a passphrase
