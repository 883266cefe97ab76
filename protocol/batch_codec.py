"""Batch MAVLink 2 framing for the few high-rate messages: one tick's frames for many senders at once.

pymavlink is the codec of record. This module only does, for many frames in one call, what
pymavlink does for one: :func:`pack_frames` gives exactly the bytes
``msg_class(*row).pack(sender)`` followed by :meth:`protocol.link.Link.send`'s sequence
increment would give, sender by sender (sequence numbers, MAVLink 2 trailing-zero
truncation, CRC with the message's CRC_EXTRA, and the signature and signing-timestamp
advance of a signing sender); :func:`unpack_frames` reads what pymavlink's parser would read
from unsigned frames of one message id and marks the rest (bad CRC, wrong id, MAVLink 1,
signed, truncated) invalid, for the caller to hand to pymavlink. Every other message goes
through pymavlink.

The messages it serves, :data:`BATCH_MESSAGES`: LOCAL_POSITION_NED and ATTITUDE (a fleet's
telemetry, 20 Hz and 5 Hz for every vehicle) and SET_POSITION_TARGET_LOCAL_NED (a ground
station's setpoints, 20 Hz to every vehicle).

How it is fast: the payloads of all frames are one numpy structured array in pymavlink's wire
order (its ``unpacker.format``), the headers are columns of one byte matrix, and the
CRC-16/MCRF4XX of every frame is computed at once. That CRC is linear over GF(2): a byte ``b``
followed by ``d`` more bytes adds ``T[d][b]`` (:data:`_CRC_TABLE`) to the final register, so
the register after a fixed-width row is one table lookup per byte and an XOR along the row.
A frame's bytes end where its (truncated) payload ends; the row's zero bytes after that add
nothing but ``d`` register shifts, which :data:`_CRC_UNSHIFT` undoes before the CRC_EXTRA
byte is added. Only signing stays per frame (HMAC-style SHA-256 over each frame, hashlib).
"""
from __future__ import annotations

import hashlib
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from operator import attrgetter

import numpy as np
from protocol.dialect import mavlink as M

MessageClass = type[M.MAVLink_message]

BATCH_MESSAGES: tuple[MessageClass, ...] = (
    M.MAVLink_local_position_ned_message,
    M.MAVLink_attitude_message,
    M.MAVLink_set_position_target_local_ned_message,
)
"""The message classes :func:`pack_frames` and :func:`unpack_frames` take."""

HEADER_BYTES = 10  # MAVLink 2: magic, len, incompat, compat, seq, sysid, compid, 3-byte msgid
CRC_BYTES = 2
MAX_PAYLOAD_BYTES = 255  # the len byte's range; pymavlink accepts (and ignores) bytes past the message's size
_MAX_CRC_DATA = HEADER_BYTES - 1 + MAX_PAYLOAD_BYTES  # the CRC covers the header after the magic, then the payload


class BatchCodecError(ValueError):
    """A batch call got a message class it does not serve, rows of the wrong shape, or a value
    (or sender id) pymavlink could not pack: nothing was packed and no sender was advanced."""


@dataclass(frozen=True)
class UnpackedFrames:
    """What :func:`unpack_frames` read: one row per frame, in the order given.

    Attributes:
        fields: (N, F) float64, the message's fields in ``msg_class.fieldnames`` order (the
            order of its constructor's arguments); rows of invalid frames are undefined.
        src_system, src_component, seq: (N,) the frames' header ids and sequence numbers.
        valid: (N,) True where the frame is a well-formed, unsigned MAVLink 2 frame of the
            message with a good CRC: what pymavlink would have accepted as this message.
    """

    fields: np.ndarray
    src_system: np.ndarray
    src_component: np.ndarray
    seq: np.ndarray
    valid: np.ndarray


# --- CRC-16/MCRF4XX (X.25), the checksum of MAVLink, for many rows at once --------------------------------------

def _crc_step(crc: np.ndarray, byte: np.ndarray | int) -> np.ndarray:
    """pymavlink's ``x25crc.accumulate`` of one byte, elementwise over int64 arrays."""
    tmp = (byte ^ crc) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


def _crc_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The tables of :func:`_crc_with_extra` (see the module docstring for the algebra).

    The step is ``crc' = L(crc) ^ B(byte)`` with ``L``, ``B`` linear, so after ``n`` bytes the
    register is ``L^n(0xFFFF) ^ XOR_j L^(n-1-j)(B(byte_j))``. Returns ``T[d, b] = L^d(B(b))``,
    ``K[w] = L^w(0xFFFF)`` and, for undoing ``s`` trailing zero bytes and then shifting once
    for the CRC_EXTRA byte, ``L^(1-s)`` split by register byte: ``lo[s, v] = L^(1-s)(v)``,
    ``hi[s, v] = L^(1-s)(v << 8)``.
    """
    byte_values = np.arange(256, dtype=np.int64)
    table = np.empty((_MAX_CRC_DATA, 256), dtype=np.int64)
    table[0] = _crc_step(np.zeros(256, dtype=np.int64), byte_values)
    for d in range(1, _MAX_CRC_DATA):
        table[d] = _crc_step(table[d - 1], 0)
    start = np.empty(_MAX_CRC_DATA + 1, dtype=np.int64)
    start[0] = 0xFFFF
    for w in range(1, _MAX_CRC_DATA + 1):
        start[w] = _crc_step(start[w - 1:w], 0)[0]
    shift = _crc_step(np.arange(1 << 16, dtype=np.int64), 0)
    unshift = np.empty_like(shift)
    unshift[shift] = np.arange(1 << 16)  # L is a bijection of the 16-bit register (the polynomial has x^0)
    lo = np.empty((_MAX_CRC_DATA + 1, 256), dtype=np.int64)
    hi = np.empty((_MAX_CRC_DATA + 1, 256), dtype=np.int64)
    lo[0], hi[0] = shift[byte_values], shift[byte_values << 8]
    for s in range(1, _MAX_CRC_DATA + 1):
        lo[s], hi[s] = unshift[lo[s - 1]], unshift[hi[s - 1]]
    return table.astype(np.uint16), start.astype(np.uint16), lo.astype(np.uint16), hi.astype(np.uint16)


_CRC_TABLE, _CRC_START, _CRC_UNSHIFT_LO, _CRC_UNSHIFT_HI = _crc_tables()
_CRC_TABLE_FLAT = _CRC_TABLE.ravel()


def _crc_with_extra(data: np.ndarray, count: np.ndarray, crc_extra: int) -> np.ndarray:
    """The MAVLink CRC of each row: its first ``count`` bytes, then ``crc_extra``.

    Args:
        data: (N, W) uint8, each row zero after its first ``count`` bytes.
        count: (N,) int, 0 <= count <= W <= 264.
        crc_extra: the message's CRC_EXTRA byte.

    Returns:
        (N,) uint16, what pymavlink's ``x25crc(buf + bytes([crc_extra])).crc`` gives.
    """
    width = data.shape[1]
    # Column j of a W-wide row is followed by W-1-j bytes; index the flat table by (distance, byte).
    distance_base = (np.arange(width - 1, -1, -1, dtype=np.intp) * 256)[:, None]
    register = np.bitwise_xor.reduce(_CRC_TABLE_FLAT[data.T + distance_base], axis=0) ^ _CRC_START[width]
    trailing = width - np.asarray(count, dtype=np.intp)
    extra = int(_CRC_TABLE[0, crc_extra])
    return _CRC_UNSHIFT_LO[trailing, register & 0xFF] ^ _CRC_UNSHIFT_HI[trailing, register >> 8] ^ np.uint16(extra)


# --- the wire layout of each message ------------------------------------------------------------------------------

_STRUCT_TO_NUMPY = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8", "q": "<i8",
                    "f": "<f4", "d": "<f8"}


@dataclass(frozen=True)
class _Layout:
    """One message's payload as numpy sees it: pymavlink's wire order and each field's limits."""

    dtype: np.dtype  # structured, packed, fields in ``ordered_fieldnames`` (wire) order
    float_columns: tuple[int, ...]  # indices into ``fieldnames`` (the rows' order) of float fields
    int_columns: tuple[int, ...]
    int_low: np.ndarray  # (len(int_columns),) float64, each integer field's range
    int_high: np.ndarray
    header_tail: bytes  # the 3 msgid bytes that end the header

    @property
    def size(self) -> int:
        return self.dtype.itemsize


def _layout(msg_class: MessageClass) -> _Layout:
    letters = msg_class.unpacker.format.lstrip("<")
    assert len(letters) == len(msg_class.ordered_fieldnames), f"{msg_class.msgname} has an array field"
    dtype = np.dtype([(name, _STRUCT_TO_NUMPY[letter]) for name, letter in zip(msg_class.ordered_fieldnames, letters)])
    assert dtype.itemsize == msg_class.unpacker.size
    floats = tuple(k for k, name in enumerate(msg_class.fieldnames) if dtype[name].kind == "f")
    ints = tuple(k for k, name in enumerate(msg_class.fieldnames) if dtype[name].kind in "iu")
    info = [np.iinfo(dtype[msg_class.fieldnames[k]]) for k in ints]
    return _Layout(dtype=dtype, float_columns=floats, int_columns=ints,
                   int_low=np.array([i.min for i in info], dtype=float),
                   int_high=np.array([i.max for i in info], dtype=float),
                   header_tail=struct.pack("<HB", msg_class.id & 0xFFFF, msg_class.id >> 16))


_LAYOUTS: dict[MessageClass, _Layout] = {cls: _layout(cls) for cls in BATCH_MESSAGES}


def _layout_of(msg_class: MessageClass) -> _Layout:
    layout = _LAYOUTS.get(msg_class)
    if layout is None:
        raise BatchCodecError(f"no batch path for {getattr(msg_class, 'msgname', msg_class)!r}; "
                              f"it serves {', '.join(c.msgname for c in BATCH_MESSAGES)}")
    return layout


# --- packing ------------------------------------------------------------------------------------------------------

_SENDER_STATE = attrgetter("seq", "srcSystem", "srcComponent", "signing.sign_outgoing")


def _payloads(msg_class: MessageClass, layout: _Layout, rows: np.ndarray) -> np.ndarray:
    """(N, size) uint8: each row packed as ``msg_class.unpacker.pack`` would, or BatchCodecError."""
    payload = np.zeros(len(rows), dtype=layout.dtype)
    names = msg_class.fieldnames
    floats = rows[:, layout.float_columns]
    with np.errstate(over="ignore"):
        singles = floats.astype(np.float32)  # IEEE round to nearest even, as struct.pack('<f') does
    # struct.pack('<f') refuses a finite double that rounds to infinity; it keeps inf and NaN.
    overflow = np.isinf(singles) & np.isfinite(floats)
    if overflow.any():
        row, col = np.argwhere(overflow)[0]
        raise BatchCodecError(f"{msg_class.msgname}: row {row} field {names[layout.float_columns[col]]} = "
                              f"{floats[row, col]!r} is too large for a float32")
    for k, column in enumerate(layout.float_columns):
        payload[names[column]] = singles[:, k]
    integers = np.trunc(rows[:, layout.int_columns])  # the int() the pymavlink path applies to a float
    bad = ~((integers >= layout.int_low) & (integers <= layout.int_high))  # NaN fails both
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise BatchCodecError(f"{msg_class.msgname}: row {row} field {names[layout.int_columns[col]]} = "
                              f"{rows[row, layout.int_columns[col]]!r} is outside its integer type")
    for k, column in enumerate(layout.int_columns):
        payload[names[column]] = integers[:, k]
    return payload.view(np.uint8).reshape(len(rows), layout.size)


def _sender_ids(msg_class: MessageClass, senders: Sequence[M.MAVLink]) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) int64 seq, srcSystem, srcComponent of each frame and (N,) bool signing, read as
    sequential ``pack`` calls would see them (a codec given twice sends seq, then seq + 1)."""
    state = [_SENDER_STATE(mav) for mav in senders]
    if len({id(mav) for mav in senders}) < len(senders):
        following: dict[int, int] = {}
        for k, mav in enumerate(senders):
            seq = following.get(id(mav), state[k][0])
            state[k] = (seq, *state[k][1:])
            following[id(mav)] = (seq + 1) & 0xFF
    ids = np.array([s[:3] for s in state], dtype=np.int64).reshape(len(senders), 3)
    if ((ids < 0) | (ids > 255)).any():
        row = int(np.argwhere((ids < 0) | (ids > 255))[0, 0])
        raise BatchCodecError(f"{msg_class.msgname}: sender {row} has seq, srcSystem, srcComponent "
                              f"{tuple(ids[row])}, outside 0..255")
    signing = np.array([bool(s[3]) for s in state], dtype=bool)
    for k in np.flatnonzero(signing):
        if senders[k].signing.secret_key is None:
            raise BatchCodecError(f"{msg_class.msgname}: sender {k} signs outgoing frames but has no key")
    return ids, signing


def pack_frames(msg_class: MessageClass, senders: Sequence[M.MAVLink], rows: np.ndarray) -> list[bytes]:
    """One MAVLink 2 frame of ``msg_class`` per sender, byte-identical to pymavlink's.

    Args:
        msg_class: one of :data:`BATCH_MESSAGES`.
        senders: the codec of each frame's link (its srcSystem, srcComponent, seq and
            signing state are used and advanced exactly as ``msg.pack(sender)`` and the
            link's sequence increment would, frame after frame, so one codec may appear
            more than once).
        rows: (N, F) the fields in ``msg_class.fieldnames`` order, in the units the message
            defines; integer fields are truncated toward zero as ``int()`` would.

    Returns:
        The N frames, in the order of ``senders``.

    Raises:
        BatchCodecError: a wrong class or shape, an integer field outside its type (or not
            finite), a finite float beyond float32's range (pymavlink's ``struct.pack``
            refuses these too), a sender id outside 0..255 or a signing sender without a
            key; then nothing is packed and no sender is changed.
    """
    layout = _layout_of(msg_class)
    rows = np.asarray(rows, dtype=float)
    n = len(senders)
    if rows.ndim != 2 or rows.shape != (n, len(msg_class.fieldnames)):
        raise BatchCodecError(f"{msg_class.msgname}: rows must be ({n}, {len(msg_class.fieldnames)}), "
                              f"got {rows.shape}")
    if n == 0:
        return []
    payload = _payloads(msg_class, layout, rows)
    ids, signing = _sender_ids(msg_class, senders)
    size = layout.size
    # MAVLink 2 drops the payload's trailing zero bytes, keeping at least one (pymavlink's _pack).
    nonzero = payload != 0
    length = np.where(nonzero.any(axis=1), size - np.argmax(nonzero[:, ::-1], axis=1), 1)
    width = HEADER_BYTES + size + CRC_BYTES
    buf = np.zeros((n, width), dtype=np.uint8)
    buf[:, 0] = M.PROTOCOL_MARKER_V2
    buf[:, 1] = length
    buf[:, 2] = np.where(signing, M.MAVLINK_IFLAG_SIGNED, 0)
    buf[:, 4:7] = ids
    buf[:, 7:10] = np.frombuffer(layout.header_tail, dtype=np.uint8)
    buf[:, HEADER_BYTES:HEADER_BYTES + size] = payload
    # The bytes after each payload are still zero, as _crc_with_extra needs.
    crc = _crc_with_extra(buf[:, 1:HEADER_BYTES + size], HEADER_BYTES - 1 + length, msg_class.crc_extra)
    rows_index = np.arange(n)
    buf[rows_index, HEADER_BYTES + length] = crc & 0xFF
    buf[rows_index, HEADER_BYTES + 1 + length] = crc >> 8
    flat = buf.tobytes()
    ends = (rows_index * width + HEADER_BYTES + CRC_BYTES + length).tolist()
    frames = [flat[k * width:end] for k, end in enumerate(ends)]
    for k in np.flatnonzero(signing).tolist():
        frames[k] = _signed(frames[k], senders[k].signing)
    next_seq = ((ids[:, 0] + 1) & 0xFF).tolist()
    for mav, seq in zip(senders, next_seq):
        mav.seq = seq
    return frames


def _signed(frame: bytes, signing: M.MAVLinkSigning) -> bytes:
    """``frame`` with its 13-byte signature, and ``signing``'s timestamp advanced, as pymavlink's
    ``MAVLink_message.sign_packet`` does (it reads the timestamp twice: to sign, then to add one)."""
    msgbuf = frame + struct.pack("<BQ", signing.link_id, signing.timestamp)[:7]
    signature = hashlib.sha256(signing.secret_key + msgbuf).digest()[:6]
    signing.timestamp += 1
    return msgbuf + signature


# --- unpacking ----------------------------------------------------------------------------------------------------

_LONGEST_FRAME = HEADER_BYTES + MAX_PAYLOAD_BYTES + CRC_BYTES  # unsigned


def unpack_frames(msg_class: MessageClass, frames: Sequence[bytes]) -> UnpackedFrames:
    """Read N frames of ``msg_class`` at once; see :class:`UnpackedFrames` for what is valid.

    A frame is valid when it is exactly one unsigned MAVLink 2 frame (magic 0xFD, incompat
    flags 0, ``len(frame) == 12 + len``) of ``msg_class``'s id with a good CRC. As in
    pymavlink, any compat flags are accepted, a payload shorter than the message is
    zero-extended and bytes past the message's size are ignored (the CRC covers them).
    Anything else (MAVLink 1, signed, other incompat flags, wrong id, bad CRC, short or long
    frames, bytes before the magic) is invalid and never raises.
    """
    layout = _layout_of(msg_class)
    n = len(frames)
    names = msg_class.fieldnames
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return UnpackedFrames(fields=np.zeros((0, len(names))), src_system=empty, src_component=empty.copy(),
                              seq=empty.copy(), valid=np.zeros(0, dtype=bool))
    size = layout.size
    lengths = np.fromiter(map(len, frames), dtype=np.intp, count=n)
    kept = lengths
    if lengths.max() > _LONGEST_FRAME:  # those cannot be valid; keep only what fits in the matrix
        frames = [f[:_LONGEST_FRAME] for f in frames]
        kept = np.minimum(lengths, _LONGEST_FRAME)
    width = max(int(kept.max()), HEADER_BYTES + size + CRC_BYTES)
    buf = np.zeros((n, width), dtype=np.uint8)
    # Row-major order of this mask is the order of the joined bytes.
    buf[np.arange(width) < kept[:, None]] = np.frombuffer(b"".join(frames), dtype=np.uint8)
    payload_length = buf[:, 1].astype(np.intp)
    tail = np.frombuffer(layout.header_tail, dtype=np.uint8)
    valid = ((lengths == HEADER_BYTES + CRC_BYTES + payload_length)
             & (buf[:, 0] == M.PROTOCOL_MARKER_V2) & (buf[:, 2] == 0) & (buf[:, 7:10] == tail).all(axis=1))
    rows_index = np.arange(n)
    crc_at = np.minimum(HEADER_BYTES + payload_length, width - CRC_BYTES)
    received_crc = buf[rows_index, crc_at].astype(np.uint16) | (buf[rows_index, crc_at + 1].astype(np.uint16) << 8)
    # What the CRC covers: the header after the magic and the payload; zero the CRC bytes and anything after.
    counted = HEADER_BYTES - 1 + payload_length
    data = buf[:, 1:width - CRC_BYTES]
    data = np.where(np.arange(data.shape[1]) < counted[:, None], data, np.uint8(0))
    counted = np.minimum(counted, data.shape[1])  # rows already invalid by length
    valid &= _crc_with_extra(data, counted, msg_class.crc_extra) == received_crc
    payload = np.ascontiguousarray(data[:, HEADER_BYTES - 1:HEADER_BYTES - 1 + size]).view(layout.dtype)[:, 0]
    fields = np.empty((n, len(names)))
    for k, name in enumerate(names):
        fields[:, k] = payload[name]
    return UnpackedFrames(fields=fields, src_system=buf[:, 5].astype(np.int64),
                          src_component=buf[:, 6].astype(np.int64), seq=buf[:, 4].astype(np.int64), valid=valid)
