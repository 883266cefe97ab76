"""MAVLink 2 message signing: keys, and which unsigned messages a vehicle still accepts.

pymavlink does the signing (HMAC-SHA256 over the frame, 48-bit timestamps in 10 µs units
since 2015-01-01, per-stream replay protection). This module parses keys the way ground
stations share them, switches a link's codec to signing, and fixes one flaw in pymavlink's
check: it records a stream's timestamp *before* comparing the signature, so one forged
packet carrying a far-future timestamp would make every genuine packet of that stream look
like a replay. :class:`SigningMAVLink` checks the signature first.
"""
from __future__ import annotations

import hashlib
import time
from collections.abc import Iterable
from pathlib import Path

from protocol.dialect import mavlink

KEY_BYTES = 32
SIGNING_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z, the MAVLink signing epoch
# Messages that read but never change a vehicle's state: accepted unsigned even with a key,
# so a ground station can still see the vehicle and read its parameters.
READ_ONLY_MESSAGES = frozenset({
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ, mavlink.MAVLINK_MSG_ID_TIMESYNC,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
})


class SigningKeyError(ValueError):
    """A signing key that is not 32 bytes of hex, a key file, or a passphrase."""


def parse_signing_key(text: str) -> bytes:
    """A 32-byte key from 64 hex digits, a file holding them (or 32 raw bytes), or a passphrase.

    A passphrase is hashed with SHA-256, as MAVProxy's ``signing setup`` does.
    """
    candidate = text.strip()
    if len(candidate) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(candidate)
        except ValueError:
            pass
    path = Path(candidate)
    if path.is_file():
        raw = path.read_bytes()
        if len(raw) == KEY_BYTES:
            return raw
        try:
            return parse_signing_key(raw.decode("ascii"))
        except (UnicodeDecodeError, SigningKeyError):
            raise SigningKeyError(f"{path}: expected 64 hex digits or 32 raw bytes") from None
    if not candidate:
        raise SigningKeyError("empty signing key")
    return hashlib.sha256(candidate.encode()).digest()


def signing_timestamp_now() -> int:
    """The current signing timestamp: 10 µs units since 2015-01-01 (wall clock)."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def enable_signing(mav: mavlink.MAVLink, key: bytes, *, link_id: int = 0,
                   allow_unsigned: Iterable[int] = ()) -> None:
    """Sign everything ``mav`` sends and accept only correctly signed, fresh packets.

    Unsigned (or wrongly signed) packets whose message id is in ``allow_unsigned`` are
    still accepted; every other one is dropped as bad data and counted by pymavlink in
    ``mav.signing.reject_count``.
    """
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"signing key must be {KEY_BYTES} bytes, got {len(key)}")
    allowed = frozenset(allow_unsigned)
    signing = mav.signing
    signing.secret_key = key
    signing.link_id = link_id
    signing.timestamp = signing_timestamp_now()
    signing.sign_outgoing = True
    signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed


class SigningMAVLink(mavlink.MAVLink):
    """The dialect's codec with the signature checked before the timestamp is recorded."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        assert key is not None
        digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            return False
        return super().check_signature(msgbuf, srcSystem, srcComponent)
