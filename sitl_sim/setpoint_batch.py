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

The common setpoint (LOCAL_NED, sane values, addressed to one vehicle that takes that frame) is
converted for the whole batch at once: type_mask groups, the checks of
:meth:`sitl_sim.autopilot.Target.problem`, NED to the fleet's ENU (:mod:`protocol.frames`'
swap, home added) in numpy, so that it reaches its vehicle as a ready
:class:`~sitl_sim.autopilot.Target` (:class:`FastTarget`); the fleet then only makes the
vehicle-dependent checks (its radio, its fence, its mode). Every other setpoint (another frame,
a refused value, a broadcast) is handed over as a :class:`SetpointFields` and goes the decoded
way, which says why it is refused.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from protocol.batch_codec import unpack_frames
from protocol.dialect import mavlink as M
from protocol.frames import TypeMask
from sitl_sim.autopilot import MAX_ABS_ACCELERATION_MPS2, MAX_ABS_POSITION_M, MAX_ABS_VELOCITY_MPS, Target

SETPOINT_CLASS = M.MAVLink_set_position_target_local_ned_message
_FORMATS = dict(zip(SETPOINT_CLASS.ordered_fieldnames, SETPOINT_CLASS.unpacker.format.lstrip("<")))
_INTEGER_COLUMNS = [k for k, name in enumerate(SETPOINT_CLASS.fieldnames) if _FORMATS[name] not in "fd"]
_FLOAT_COLUMNS = [k for k, name in enumerate(SETPOINT_CLASS.fieldnames) if _FORMATS[name] in "fd"]
# A row is rebuilt in fieldnames order from its integer and float columns: they lie in two runs.
assert _INTEGER_COLUMNS + _FLOAT_COLUMNS == list(range(len(SETPOINT_CLASS.fieldnames)))
_COLUMN = {name: k for k, name in enumerate(SETPOINT_CLASS.fieldnames)}
# NED (x north, y east, z down) columns of each group, gathered as ENU (east, north, up): protocol.frames.ned_to_enu_xyz.
_ENU_GATHER = {group: [_COLUMN[f"{prefix}{axis}"] for axis in "yxz"]
               for group, prefix in (("position", ""), ("velocity", "v"), ("acceleration", "af"))}
_FLIP_Z = np.array([1.0, 1.0, -1.0])
_IGNORE_BITS = {"position": int(TypeMask.POSITION_IGNORE), "velocity": int(TypeMask.VELOCITY_IGNORE),
                "acceleration": int(TypeMask.ACCELERATION_IGNORE)}
_LIMITS = {"position": MAX_ABS_POSITION_M, "velocity": MAX_ABS_VELOCITY_MPS, "acceleration": MAX_ABS_ACCELERATION_MPS2}
_YAW_IGNORE = int(TypeMask.YAW_IGNORE)
_YAW_RATE_IGNORE = int(TypeMask.YAW_RATE_IGNORE)
MAX_ABS_YAW_RAD = 4 * math.pi  # as Target.problem
MAX_ABS_YAW_RATE_RADPS = 20.0


class SetpointFields(NamedTuple(SETPOINT_CLASS.msgname, [(name, float) for name in SETPOINT_CLASS.fieldnames])):
    """One SET_POSITION_TARGET_LOCAL_NED's fields, under pymavlink's names (positions m, NED, in the
    message's ``coordinate_frame``; velocities m/s; yaw rad; the integer fields as int), read from a raw frame.

    A tuple: made in one call per setpoint, thousands a second in a big fleet."""

    __slots__ = ()

    @staticmethod
    def get_msgId() -> int:  # noqa: N802 - pymavlink's name, which the fleet's dispatch calls
        return SETPOINT_CLASS.id


class FastTarget(NamedTuple):
    """A LOCAL_NED setpoint converted with its batch: vehicle ``index`` of the fleet is to be offered ``target``
    (fleet frame, ENU; its values already pass :meth:`~sitl_sim.autopilot.Target.problem`)."""

    index: int
    target: Target


def read_setpoints(frames: list[bytes], decode: Callable[[int], M.MAVLink_message | None], *,
                   route_tables: np.ndarray, route_of: np.ndarray, home_enu_m: np.ndarray,
                   takes_local_ned: np.ndarray) -> list[FastTarget | SetpointFields | M.MAVLink_message | None]:
    """Each of ``frames`` (raw SET_POSITION_TARGET_LOCAL_NED, in order) as a :class:`FastTarget` or a
    :class:`SetpointFields`, or, where the batch decoder did not take frame k, as ``decode(k)`` (pymavlink)
    reads it: a message, or None if it cannot.

    Args:
        route_tables: (T, 256) int: table t maps a target_system to the fleet index of the vehicle a frame
            from link t reaches by it alone (its own link's vehicle, or the shared port's vehicle of that id),
            -1 where that takes more (a broadcast on a shared port) or reaches none: those go the decoded way.
        route_of: (len(frames),) int, the table of each frame's link.
        home_enu_m: (N, 3) every vehicle's home, fleet-frame ENU m (a LOCAL_NED position is relative to it).
        takes_local_ned: (N,) bool, whether vehicle i's family takes MAV_FRAME_LOCAL_NED.
    """
    unpacked = unpack_frames(SETPOINT_CLASS, frames)
    valid = unpacked.valid
    fields = unpacked.fields
    n = len(frames)
    fast = np.zeros(n, bool)
    index = np.full(n, -1, np.int64)
    if n:
        good = valid & (fields[:, _COLUMN["coordinate_frame"]] == M.MAV_FRAME_LOCAL_NED)
        target_system = np.where(good, fields[:, _COLUMN["target_system"]], 0).astype(np.int64)
        index = np.where(good, route_tables[route_of, target_system & 0xFF], -1)
        fast = good & (index >= 0)
        fast[fast] &= takes_local_ned[index[fast]]
    rows = fields[fast]
    targets = _targets(rows, home_enu_m[index[fast]]) if len(rows) else []
    fast_rows = iter([FastTarget(i, t) if t is not None else None
                      for i, t in zip(index[fast].tolist(), targets)])
    slow = valid & ~fast
    make = SetpointFields._make
    slow_fields = fields[slow]  # an invalid row is undefined (NaN, say), so it is never cast to int
    slow_rows = iter([make(ints + floats) for ints, floats in zip(
        slow_fields[:, _INTEGER_COLUMNS].astype(np.int64).tolist(), slow_fields[:, _FLOAT_COLUMNS].tolist())])
    items: list[FastTarget | SetpointFields | M.MAVLink_message | None] = []
    append = items.append
    for k, (ok, quick) in enumerate(zip(valid.tolist(), fast.tolist())):
        if quick:
            item = next(fast_rows)
            # A value Target.problem refuses: the decoded way, which says why.
            append(item if item is not None else make(_as_fields_row(fields[k])))
        elif ok:
            append(next(slow_rows))
        else:
            append(decode(k))
    return items


def _as_fields_row(row: np.ndarray) -> list[float | int]:
    """One row of unpacked fields as :class:`SetpointFields` takes it (integer fields as int)."""
    return [int(row[k]) for k in _INTEGER_COLUMNS] + row[_FLOAT_COLUMNS].tolist()


def _targets(rows: np.ndarray, home_enu_m: np.ndarray) -> list[Target | None]:
    """The targets of LOCAL_NED setpoint ``rows`` (fields in fieldnames order) of vehicles homed at
    ``home_enu_m`` (fleet ENU, m), as :func:`sitl_sim.setpoints.local_target` makes them; None for a row
    whose values :meth:`~sitl_sim.autopilot.Target.problem` refuses."""
    mask = rows[:, _COLUMN["type_mask"]].astype(np.int64)
    used = {group: (mask & bit) == 0 for group, bit in _IGNORE_BITS.items()}
    vectors = {group: rows[:, columns] * _FLIP_Z for group, columns in _ENU_GATHER.items()}
    vectors["position"] = home_enu_m + vectors["position"]
    sane = used["position"] | used["velocity"] | used["acceleration"]
    with np.errstate(invalid="ignore"):
        for group, limit in _LIMITS.items():
            # |c| <= limit is False for NaN: as Target.problem's test.
            sane &= ~used[group] | (np.abs(vectors[group]) <= limit).all(axis=1)
        use_yaw = (mask & _YAW_IGNORE) == 0
        yaw_ned = rows[:, _COLUMN["yaw"]]
        # protocol.frames.yaw_ned_to_enu_float, elementwise (numpy's % is Python's on floats).
        yaw_enu = (math.pi / 2.0 - yaw_ned + math.pi) % (2.0 * math.pi) - math.pi
        sane &= ~use_yaw | (np.isfinite(yaw_enu) & (np.abs(yaw_enu) <= MAX_ABS_YAW_RAD))
        use_rate = (mask & _YAW_RATE_IGNORE) == 0
        rate_enu = -rows[:, _COLUMN["yaw_rate"]]
        sane &= ~use_rate | (np.isfinite(rate_enu) & (np.abs(rate_enu) <= MAX_ABS_YAW_RATE_RADPS))
    pos, vel, acc = (list(vectors[g]) for g in ("position", "velocity", "acceleration"))
    targets: list[Target | None] = []
    append = targets.append
    for k, (ok, up, uv, ua, uy, ur, yaw, rate) in enumerate(zip(
            sane.tolist(), used["position"].tolist(), used["velocity"].tolist(), used["acceleration"].tolist(),
            use_yaw.tolist(), use_rate.tolist(), yaw_enu.tolist(), rate_enu.tolist())):
        append(Target(pos[k] if up else None, vel[k] if uv else None, acc[k] if ua else None,
                      yaw if uy else None, rate if ur else None) if ok else None)
    return targets
