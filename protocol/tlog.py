"""Telemetry logs (``.tlog``) as MAVProxy and QGroundControl write them.

A ``.tlog`` is a plain sequence of records, each one MAVLink frame (1 or 2, exactly as sent
or received) after an 8-byte big-endian uint64 of microseconds since the Unix epoch. That is
what pymavlink's ``mavutil.mavlink_connection(path)``, ``mavlogdump.py`` and MAVExplorer read.

:class:`TlogWriter` records through a large buffered file, so that a frame costs a memory
copy and the disk is written a buffer at a time; its :meth:`TlogWriter.tap` is a link's
``packet_tap``. A write error does not stop the flight: recording stops, and
:attr:`TlogWriter.error` says why.

:func:`read_tlog` yields the records of a file and raises :class:`TlogDamaged`, naming the
byte offset of the first bad record, where the file is truncated or corrupt; the records
before it have been yielded.
"""
from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from protocol.dialect import mavlink
from protocol.link import Direction, Message

TLOG_BUFFER_BYTES = 1 << 20
TIMESTAMP_BYTES = 8
# A timestamp outside these years means we are not at the start of a record.
EARLIEST_TIMESTAMP_US = 946_684_800_000_000  # 2000-01-01
LATEST_TIMESTAMP_US = 4_102_444_800_000_000  # 2100-01-01
_V1_HEADER_BYTES = 6
_V2_HEADER_BYTES = 10
_CRC_BYTES = 2
_SIGNATURE_BYTES = 13
_STAMP = struct.Struct(">Q")


class TlogError(Exception):
    """A ``.tlog`` cannot be opened, written or read; the message names the file."""


class TlogDamaged(TlogError):
    """The log is truncated or corrupt at byte ``offset``; everything before it was read."""

    def __init__(self, path: Path, offset: int, reason: str) -> None:
        super().__init__(f"{path}: {reason} at byte offset {offset}")
        self.offset = offset
        self.reason = reason


class TlogWriter:
    """Records MAVLink frames to a new ``.tlog`` at ``path`` (replaced if it exists).

    Args:
        path: the file to write.
        clock: wall clock, s since the Unix epoch, read once per frame.

    Raises:
        TlogError: the file cannot be created.
    """

    def __init__(self, path: Path, *, clock: Callable[[], float] = time.time) -> None:
        self.path = path
        self.rx_packets = 0
        self.tx_packets = 0
        self.error: str | None = None
        self._clock = clock
        try:
            self._file: IO[bytes] | None = open(path, "wb", buffering=TLOG_BUFFER_BYTES)  # noqa: SIM115
        except OSError as exc:
            raise TlogError(f"cannot create {path}: {exc.strerror or exc}") from None

    def __repr__(self) -> str:
        return f"<TlogWriter {str(self.path)!r} rx={self.rx_packets} tx={self.tx_packets}>"

    def tap(self, direction: Direction, frame: bytes) -> None:
        """Record one frame a link received (``"rx"``) or sent (``"tx"``); a link's ``packet_tap``."""
        if self.write(frame):
            if direction == "rx":
                self.rx_packets += 1
            else:
                self.tx_packets += 1

    def write(self, frame: bytes) -> bool:
        """Record one frame, stamped now; False once recording has stopped (closed or failed)."""
        file = self._file
        if file is None:
            return False
        try:
            file.write(_STAMP.pack(int(self._clock() * 1e6)))
            file.write(frame)
        except OSError as exc:
            self._fail(exc)
            return False
        return True

    def _fail(self, exc: OSError) -> None:
        self.error = f"cannot write {self.path}: {exc.strerror or exc}"
        file, self._file = self._file, None
        if file is not None:
            try:
                file.close()
            except OSError:
                pass  # the first error is the one reported

    def close(self) -> None:
        """Flush and close; idempotent. A failure is kept in :attr:`error`."""
        file, self._file = self._file, None
        if file is None:
            return
        try:
            file.close()
        except OSError as exc:
            self.error = f"cannot write {self.path}: {exc.strerror or exc}"

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


@dataclass(frozen=True)
class TlogRecord:
    """One record: its timestamp (s since the Unix epoch), byte offset, and decoded message."""

    time_s: float
    offset: int
    message: Message


def read_tlog(path: Path) -> Iterator[TlogRecord]:
    """The records of the ``.tlog`` at ``path``, in file order.

    Frames of message ids the dialect does not know are skipped (their CRC cannot be
    checked); anything else that is not a well-formed record stops the reading.

    Raises:
        TlogError: the file cannot be read.
        TlogDamaged: a truncated record, a bad timestamp, frame start or CRC, at its offset.
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TlogError(f"cannot read {path}: {exc.strerror or exc}") from None
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = False
    offset, size = 0, len(data)
    while offset < size:
        if size - offset < TIMESTAMP_BYTES + _V1_HEADER_BYTES:
            raise TlogDamaged(path, offset, "truncated record")
        (stamp_us,) = _STAMP.unpack_from(data, offset)
        if not EARLIEST_TIMESTAMP_US <= stamp_us <= LATEST_TIMESTAMP_US:
            raise TlogDamaged(path, offset, "implausible timestamp")
        start = offset + TIMESTAMP_BYTES
        frame_bytes = _frame_length(data, start)
        if frame_bytes is None:
            raise TlogDamaged(path, offset, f"no MAVLink frame start (byte 0x{data[start]:02x})")
        end = start + frame_bytes
        if end > size:
            raise TlogDamaged(path, offset, "truncated record")
        try:
            message = parser.decode(bytearray(data[start:end]))
        except mavlink.MAVError as exc:
            raise TlogDamaged(path, offset, f"bad frame ({exc})") from None
        if message.get_msgId() >= 0:  # MAVLink_unknown is -2
            yield TlogRecord(time_s=stamp_us * 1e-6, offset=offset, message=message)
        offset = end


def _frame_length(data: bytes, start: int) -> int | None:
    """Bytes of the MAVLink frame at ``start`` (from its header), None if no frame starts there."""
    magic = data[start]
    if magic == mavlink.PROTOCOL_MARKER_V2:
        signed = data[start + 2] & mavlink.MAVLINK_IFLAG_SIGNED
        return _V2_HEADER_BYTES + data[start + 1] + _CRC_BYTES + (_SIGNATURE_BYTES if signed else 0)
    if magic == mavlink.PROTOCOL_MARKER_V1:
        return _V1_HEADER_BYTES + data[start + 1] + _CRC_BYTES
    return None
