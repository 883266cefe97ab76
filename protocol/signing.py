"""MAVLink 2 message signing: keys, and which unsigned messages a vehicle still accepts.

pymavlink does the signing (HMAC-SHA256 over the frame, 48-bit timestamps in 10 µs units
since 2015-01-01, per-stream replay protection). This module parses keys the way ground
stations share them, switches a link's codec to signing, and fixes one flaw in pymavlink's
check: it records a stream's timestamp *before* comparing the signature, so one forged
packet carrying a far-future timestamp would make every genuine packet of that stream look
like a replay. :class:`SigningMAVLink` checks the signature first.

Timestamps follow the wall clock. pymavlink sets a stream's timestamp once and then adds one
per packet sent, so a vehicle that has been up for minutes sends timestamps far behind the
wall clock, and a ground station that starts later drops them as a stale new stream (more than
a minute old). :class:`SigningMAVLink`'s timestamp is never behind the wall clock (the
MAVLink spec's advice); both ends need clocks within a minute of each other. A sped-up
simulation changes nothing here: signing time is wall time, not sim time.

:class:`SigningConfig` is what :func:`protocol.link.open_link` takes to sign a link.
"""
from __future__ import annotations

import hashlib
import re
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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
# The reason pymavlink gives a frame it drops for its signature (unsigned, wrong key, replayed).
SIGNATURE_REJECTED = "Invalid signature"
_HEX_RUN = re.compile(r"[0-9a-fA-F]{32,}")
_KEY_FILE_SUFFIXES = (".key", ".hex", ".txt", ".bin")


class SigningKeyError(ValueError):
    """A signing key that is not 32 bytes of hex, a key file, or a passphrase."""


def parse_signing_key(text: str) -> bytes:
    """A 32-byte key from 64 hex digits, a file holding them (or 32 raw bytes), or a passphrase.

    A passphrase is hashed with SHA-256, as MAVProxy's ``signing setup`` does. Two typos are
    errors rather than passphrases, since a wrong key only shows as silence: a run of 32 or more
    hex digits that is not 64 long, and a path (it has a ``/`` or ends in .key, .hex, .txt or
    .bin) that names no file. Error messages never repeat the key.
    """
    candidate = text.strip()
    if len(candidate) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(candidate)
        except ValueError:
            pass
    if _HEX_RUN.fullmatch(candidate):
        raise SigningKeyError(f"a hex signing key has {2 * KEY_BYTES} digits, this one has {len(candidate)}")
    path = Path(candidate).expanduser()
    if ("/" in candidate or candidate.lower().endswith(_KEY_FILE_SUFFIXES)) and not path.is_file():
        raise SigningKeyError(f"{candidate}: no such key file")
    if path.is_file():
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise SigningKeyError(f"{path}: cannot read the key file: {exc.strerror or exc}") from None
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


def _check_key(key: bytes) -> None:
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"signing key must be {KEY_BYTES} bytes, got {len(key)}")


@dataclass(frozen=True, kw_only=True)
class SigningConfig:
    """How one link signs: the shared key, this link's id, what it accepts unsigned.

    Attributes:
        key: the 32-byte secret (see :func:`parse_signing_key`); left out of the repr.
        link_id: the link id this end signs with (0..255). Give each link of one system its
            own, so a receiver keeps one replay window per link.
        allow_unsigned: message ids accepted unsigned, or wrongly signed (pymavlink consults
            this list for both). A vehicle passes :data:`READ_ONLY_MESSAGES`; a ground
            station nothing.
    """

    key: bytes = field(repr=False)
    link_id: int = 0
    allow_unsigned: frozenset[int] = frozenset()

    def __post_init__(self) -> None:
        _check_key(self.key)
        if not 0 <= self.link_id <= 255:
            raise ValueError(f"SigningConfig.link_id must be 0..255, got {self.link_id}")
        object.__setattr__(self, "allow_unsigned", frozenset(self.allow_unsigned))

    def apply(self, mav: mavlink.MAVLink) -> None:
        """Switch ``mav`` (and every parser sharing its ``signing``) to this configuration."""
        enable_signing(mav, self.key, link_id=self.link_id, allow_unsigned=self.allow_unsigned)


def enable_signing(mav: mavlink.MAVLink, key: bytes, *, link_id: int = 0,
                   allow_unsigned: Iterable[int] = ()) -> None:
    """Sign everything ``mav`` sends and accept only correctly signed, fresh packets.

    Unsigned (or wrongly signed) packets whose message id is in ``allow_unsigned`` are
    still accepted; every other one is dropped as bad data (reason
    :data:`SIGNATURE_REJECTED`) and counted by pymavlink in ``mav.signing.reject_count``.
    """
    _check_key(key)
    allowed = frozenset(allow_unsigned)
    signing = mav.signing
    signing.secret_key = key
    signing.link_id = link_id
    signing.timestamp = signing_timestamp_now()
    signing.sign_outgoing = True
    signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed


def share_replay_window(primary: mavlink.MAVLink, other: mavlink.MAVLink) -> None:
    """Give ``other`` the replay window of ``primary``: from now on both record every stream in one table.

    For one system served on several links (a vehicle on UDP and TCP): a frame accepted on
    one of them is then a replay on the other. Call it before ``other`` receives anything.
    """
    other.signing.stream_timestamps = primary.signing.stream_timestamps


class WallClockSigning(mavlink.MAVLinkSigning):
    """pymavlink's signing state, with a timestamp never behind the wall clock (see the module)."""

    def __init__(self) -> None:
        self._timestamp = 0
        super().__init__()

    @property
    def timestamp(self) -> int:  # type: ignore[override]
        return max(self._timestamp, signing_timestamp_now())

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._timestamp = value


class SigningMAVLink(mavlink.MAVLink):
    """The dialect's codec with the signature checked before the timestamp is recorded, and
    wall-clock timestamps (:class:`WallClockSigning`). Without a key it is the plain codec."""

    def __init__(self, file: Any, srcSystem: int = 0, srcComponent: int = 0, use_native: bool = False) -> None:
        super().__init__(file, srcSystem=srcSystem, srcComponent=srcComponent, use_native=use_native)
        self.signing = WallClockSigning()

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        assert key is not None
        digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            return False
        return super().check_signature(msgbuf, srcSystem, srcComponent)
