"""A datagram's SET_POSITION_TARGET_LOCAL_NED read in one pass (``sitl-fleet --codec batch``).

A ground station sends every vehicle a setpoint 20 times a second, and on a shared port a
datagram carries a score of them. With ``--codec batch`` the fleet's UDP links hand these
frames over undecoded (:meth:`protocol.link.Link.take_raw`: the link has checked their CRC,
counted, tapped and bound them) and :func:`read_setpoints` reads them all in one
:func:`protocol.batch_codec.unpack_frames` call. Each comes out as a :class:`SetpointFields`,
which carries the message's fields under their pymavlink names, so the endpoint's handler
(:mod:`sitl_sim.setpoints`) reads it as it reads the decoded message. A frame the batch
decoder does not take is decoded by pymavlink (its link's ``decode_raw``) and goes the
decoded way; one pymavlink rejects too is counted as unparsable, as the link would have.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from protocol.batch_codec import unpack_frames
from protocol.dialect import mavlink as M

SETPOINT_CLASS = M.MAVLink_set_position_target_local_ned_message
_FORMATS = dict(zip(SETPOINT_CLASS.ordered_fieldnames, SETPOINT_CLASS.unpacker.format.lstrip("<")))
_INTEGER_COLUMNS = [k for k, name in enumerate(SETPOINT_CLASS.fieldnames) if _FORMATS[name] not in "fd"]
_FLOAT_COLUMNS = [k for k, name in enumerate(SETPOINT_CLASS.fieldnames) if _FORMATS[name] in "fd"]
# A row is rebuilt in fieldnames order from its integer and float columns: they lie in two runs.
assert _INTEGER_COLUMNS + _FLOAT_COLUMNS == list(range(len(SETPOINT_CLASS.fieldnames)))


class SetpointFields(NamedTuple(SETPOINT_CLASS.msgname, [(name, float) for name in SETPOINT_CLASS.fieldnames])):
    """One SET_POSITION_TARGET_LOCAL_NED's fields, under pymavlink's names (positions m, NED, in the
    message's ``coordinate_frame``; velocities m/s; yaw rad; the integer fields as int), read from a raw frame.

    A tuple: made in one call per setpoint, thousands a second in a big fleet."""

    __slots__ = ()

    @staticmethod
    def get_msgId() -> int:  # noqa: N802 - pymavlink's name, which the fleet's dispatch calls
        return SETPOINT_CLASS.id


def read_setpoints(frames: list[bytes], decode: Callable[[int], M.MAVLink_message | None]
                   ) -> list[SetpointFields | M.MAVLink_message | None]:
    """Each of ``frames`` (raw SET_POSITION_TARGET_LOCAL_NED, in order) as :class:`SetpointFields`, or, where
    the batch decoder did not take frame k, as ``decode(k)`` (pymavlink) reads it: a message, or None if it cannot."""
    unpacked = unpack_frames(SETPOINT_CLASS, frames)
    valid = unpacked.valid
    fields = unpacked.fields[valid]  # an invalid row is undefined (NaN, say), so it is never cast to int
    make = SetpointFields._make
    rows = iter([make(ints + floats) for ints, floats in zip(fields[:, _INTEGER_COLUMNS].astype(np.int64).tolist(),
                                                             fields[:, _FLOAT_COLUMNS].tolist())])
    return [next(rows) if ok else decode(k) for k, ok in enumerate(valid.tolist())]
