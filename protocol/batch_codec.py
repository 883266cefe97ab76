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
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from protocol.dialect import mavlink as M

MessageClass = type[M.MAVLink_message]

BATCH_MESSAGES: tuple[MessageClass, ...] = (
    M.MAVLink_local_position_ned_message,
    M.MAVLink_attitude_message,
    M.MAVLink_set_position_target_local_ned_message,
)
"""The message classes :func:`pack_frames` and :func:`unpack_frames` take."""


class BatchCodecError(ValueError):
    """A batch call got a message class it does not serve, or rows of the wrong shape."""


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


def _check_class(msg_class: MessageClass) -> None:
    if msg_class not in BATCH_MESSAGES:
        raise BatchCodecError(f"no batch path for {getattr(msg_class, 'msgname', msg_class)!r}; "
                              f"it serves {', '.join(c.msgname for c in BATCH_MESSAGES)}")


def pack_frames(msg_class: MessageClass, senders: Sequence[M.MAVLink], rows: np.ndarray) -> list[bytes]:
    """One MAVLink 2 frame of ``msg_class`` per sender, byte-identical to pymavlink's.

    Args:
        msg_class: one of :data:`BATCH_MESSAGES`.
        senders: the codec of each frame's link (its srcSystem, srcComponent, seq and
            signing state are used and advanced exactly as ``msg.pack(sender)`` and the
            link's sequence increment would).
        rows: (N, F) the fields in ``msg_class.fieldnames`` order; integer fields are
            truncated to int as pymavlink's ``struct.pack`` would refuse a float.

    Returns:
        The N frames, in the order of ``senders``.
    """
    _check_class(msg_class)
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape != (len(senders), len(msg_class.fieldnames)):
        raise BatchCodecError(f"{msg_class.msgname}: rows must be ({len(senders)}, {len(msg_class.fieldnames)}), "
                              f"got {rows.shape}")
    integer = [fmt not in "fd" for fmt in _field_formats(msg_class)]
    frames = []
    for mav, row in zip(senders, rows.tolist()):
        msg = msg_class(*(int(v) if is_int else v for v, is_int in zip(row, integer)))
        frames.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
    return frames


def unpack_frames(msg_class: MessageClass, frames: Sequence[bytes]) -> UnpackedFrames:
    """Read N frames of ``msg_class`` at once; see :class:`UnpackedFrames` for what is valid."""
    _check_class(msg_class)
    n = len(frames)
    fields = np.full((n, len(msg_class.fieldnames)), np.nan)
    src_system = np.zeros(n, dtype=np.int64)
    src_component = np.zeros(n, dtype=np.int64)
    seq = np.zeros(n, dtype=np.int64)
    valid = np.zeros(n, dtype=bool)
    for i, frame in enumerate(frames):
        if len(frame) < 12 or frame[0] != M.PROTOCOL_MARKER_V2 or frame[2] & M.MAVLINK_IFLAG_SIGNED:
            continue
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        try:
            msgs = parser.parse_buffer(bytes(frame)) or []
        except M.MAVError:
            continue
        if len(msgs) != 1 or msgs[0].get_msgId() != msg_class.id:
            continue
        msg = msgs[0]
        fields[i] = [getattr(msg, name) for name in msg_class.fieldnames]
        src_system[i], src_component[i], seq[i] = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()
        valid[i] = True
    return UnpackedFrames(fields=fields, src_system=src_system, src_component=src_component, seq=seq, valid=valid)


def _field_formats(msg_class: MessageClass) -> list[str]:
    """The struct format letter of each field, in ``fieldnames`` order."""
    letters = msg_class.unpacker.format.lstrip("<")
    by_name = dict(zip(msg_class.ordered_fieldnames, letters))
    return [by_name[name] for name in msg_class.fieldnames]
