"""A datagram's SET_POSITION_TARGET_LOCAL_NED read in one pass (``sitl-fleet --codec batch``).

A ground station sends every vehicle a setpoint 20 times a second, and on a shared port a
datagram carries a score of them. With ``--codec batch`` the fleet's UDP links hand these
frames over undecoded (:meth:`protocol.link.Link.take_raw`: the link has checked their CRC,
counted, tapped and bound them) and :func:`read_setpoints` reads them all in one
:func:`protocol.batch_codec.unpack_frames` call. Each comes out as a :class:`SetpointFields`,
which carries the message's fields under their pymavlink names, so the endpoint's handler
(:mod:`sitl_sim.setpoints`) reads it as it reads the decoded message. A frame the batch
decoder does not take is decoded by pymavlink (the link's ``decode_raw``) and goes the
decoded way; one pymavlink rejects too is counted as unparsable, as the link would have.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

from protocol.batch_codec import unpack_frames
from protocol.dialect import mavlink as M

SETPOINT_CLASS = M.MAVLink_set_position_target_local_ned_message
_INTEGER_FIELDS = frozenset(name for name, fmt in zip(SETPOINT_CLASS.ordered_fieldnames,
                                                      SETPOINT_CLASS.unpacker.format.lstrip("<"))
                            if fmt not in "fd")


class SetpointFields:
    """One SET_POSITION_TARGET_LOCAL_NED's fields, under pymavlink's names (positions m, NED, in the
    message's ``coordinate_frame``; velocities m/s; yaw rad; integers as int), read from a raw frame."""

    __slots__ = SETPOINT_CLASS.fieldnames

    def __init__(self, values: list[Any]) -> None:
        for name, value in zip(SETPOINT_CLASS.fieldnames, values):
            setattr(self, name, int(value) if name in _INTEGER_FIELDS else value)

    @staticmethod
    def get_msgId() -> int:  # noqa: N802 - pymavlink's name, which the fleet's dispatch calls
        return SETPOINT_CLASS.id


def read_setpoints(frames: list[bytes], decode: Callable[[bytes], M.MAVLink_message | None]
                   ) -> Iterator[SetpointFields | M.MAVLink_message | None]:
    """Each of ``frames`` (raw SET_POSITION_TARGET_LOCAL_NED, in order) as :class:`SetpointFields`, or, where
    the batch decoder did not take it, as ``decode`` (pymavlink) reads it: a message, or None if it cannot."""
    unpacked = unpack_frames(SETPOINT_CLASS, frames)
    for frame, valid, row in zip(frames, unpacked.valid.tolist(), unpacked.fields.tolist()):
        yield SetpointFields(row) if valid else decode(frame)
