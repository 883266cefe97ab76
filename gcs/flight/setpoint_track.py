"""The leader's setpoints and positions tick by tick, read back from a flight's ``.tlog``.

From the log's notes (:mod:`gcs.flight.flight_log`): the start names the leader and the tick
rate; each tick note k marks where tick k was sampled. The setpoint the ground station sent the
leader during tick k is the state for the end of that tick; the leader's latest LOCAL_POSITION_NED
at tick note k + 1 (the report tick k + 1 was sampled from) is where it then was. Both stay in the
leader's local NED frame. :func:`gcs.record.setpoint_lag.setpoint_lag` of the pair is the
flight's lag, defined as offline.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs.flight.flight_log import FlightLog, parse_note
from protocol.tlog import TlogError, TlogRecord, read_tlog


class TrackError(ValueError):
    """The log cannot be written or read, or holds no formation (no start note, or no tick with a
    setpoint to the leader); the message names the file."""


@dataclass(frozen=True, kw_only=True)
class LeaderTrack:
    """The leader's setpoints (K, 3) and its positions at the instants they were for (K, 3), local NED, m;
    the tick period, s; and the type_mask of each setpoint (K,)."""

    setpoints_m: np.ndarray
    positions_m: np.ndarray
    tick_s: float
    type_masks: tuple[int, ...]


def _records(path: Path) -> Iterator[TlogRecord]:
    try:
        yield from read_tlog(path)
    except TlogError as exc:
        raise TrackError(str(exc)) from None


def leader_track(path: Path) -> LeaderTrack:
    """The :class:`LeaderTrack` of the formation in the ``.tlog`` at ``path`` (written by ``gcs run --tlog``).

    Raises:
        TrackError: the log cannot be read, is damaged, or holds no formation.
    """
    gcs_id = leader = None
    rate_hz = 0.0
    setpoints: list[tuple[float, float, float]] = []
    positions: list[tuple[float, float, float]] = []
    masks: list[int] = []
    sent: tuple[tuple[float, float, float], int] | None = None  # the leader's setpoint of the current tick
    position: tuple[float, float, float] | None = None
    ticking = False
    for record in _records(path):
        msg = record.message
        note = parse_note(msg)
        if note is not None:
            gcs_id = msg.get_srcSystem()
            if note.kind == "start":
                leader, rate_hz = note.system_ids[0], note.rate_hz
            elif note.kind in ("tick", "done", "stopped"):
                if sent is not None and position is not None:
                    setpoints.append(sent[0])
                    masks.append(sent[1])
                    positions.append(position)
                sent, ticking = None, note.kind == "tick"
            continue
        sysid, kind = msg.get_srcSystem(), msg.get_type()
        if kind == "LOCAL_POSITION_NED" and sysid == leader:
            position = (msg.x, msg.y, msg.z)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and ticking and sysid == gcs_id and msg.target_system == leader:
            sent = ((msg.x, msg.y, msg.z), msg.type_mask)
    if leader is None or not setpoints:
        raise TrackError(f"{path}: no formation with setpoints to its leader")
    return LeaderTrack(setpoints_m=np.array(setpoints), positions_m=np.array(positions), tick_s=1.0 / rate_hz,
                       type_masks=tuple(masks))


def recording(path: Path) -> FlightLog:
    """A :class:`~gcs.flight.flight_log.FlightLog` at ``path``, for a flight whose track will be read back.

    Raises:
        TrackError: the file cannot be created.
    """
    try:
        return FlightLog(path)
    except TlogError as exc:
        raise TrackError(str(exc)) from None
