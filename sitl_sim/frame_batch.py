"""One phase of a tick's sends for the whole fleet, the high-rate telemetry packed in one call per message.

``sitl-fleet --codec batch`` (the default) sends each phase of a tick (the position reports,
then the rest, see :meth:`sitl_sim.fleet.SitlFleet.tick`) through a :class:`FrameBatch`:
every vehicle's stream schedule runs as before, but a LOCAL_POSITION_NED or ATTITUDE that
falls due is only given its place (and its sequence number) in the phase, and once every
vehicle has had its turn the frames of each message are made for all the vehicles due in one
:func:`protocol.batch_codec.pack_frames` call, their fields straight from the tick's
:class:`sitl_sim.telemetry.FleetTelemetry` arrays. Every other message is packed by
pymavlink at its turn. The frames then leave in the order they were given, each on its
vehicle's link (:meth:`send_bytes`: taps, ``--out`` destinations, impairment, corking all
as for a frame packed by ``link.send``), so the wire carries the same bytes in the same order
as ``--codec pymavlink``, which packs message by message.

A signing fleet does not batch: a signature's timestamp follows the order frames are
packed in, which the batch would change (:class:`sitl_sim.fleet.SitlFleet` falls back).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from protocol.batch_codec import pack_frames
from protocol.dialect import mavlink as M
from sitl_sim.telemetry import FleetTelemetry

BATCHED_IDS = frozenset({M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE})
"""The streams a :class:`FrameBatch` packs for the whole fleet at once."""
_CLASSES = {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: M.MAVLink_local_position_ned_message,
            M.MAVLINK_MSG_ID_ATTITUDE: M.MAVLink_attitude_message}


class Voice(Protocol):
    """What a vehicle sends through: a :class:`~protocol.link.Link`, a
    :class:`~sitl_sim.links.LinkGroup` or a :class:`~sitl_sim.shared_port.PortVoice`."""

    mav: M.MAVLink

    def send_bytes(self, buf: bytes) -> None: ...


class FrameBatch:
    """The frames of one phase of one tick, in the order the vehicles sent them.

    Args:
        telemetry: the tick's snapshot, where the batched messages' fields come from.
        now_s: sim time of the tick, s (the batched messages' ``time_boot_ms``).
    """

    __slots__ = ("_telemetry", "_time_boot_ms", "_voices", "_frames", "_slots")

    def __init__(self, telemetry: FleetTelemetry, now_s: float) -> None:
        self._telemetry = telemetry
        self._time_boot_ms = round(now_s * 1000)  # as the builders round it (sitl_sim.telemetry)
        self._voices: list[Voice] = []
        self._frames: list[bytes | None] = []  # None: a batched frame's place, filled by flush()
        # message id -> (vehicle indices, voices, reserved sequence numbers, places in _frames)
        self._slots: dict[int, tuple[list[int], list[Voice], list[int], list[int]]] = {}

    def send(self, voice: Voice, msg: M.MAVLink_message) -> None:
        """Pack ``msg`` now with ``voice``'s ids and next sequence number, as ``voice.send`` would;
        it leaves at its turn in :meth:`flush`."""
        mav = voice.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        self._voices.append(voice)
        self._frames.append(buf)

    def reserve(self, voice: Voice, index: int, msg_id: int) -> None:
        """Give vehicle ``index``'s ``msg_id`` (one of :data:`BATCHED_IDS`) its place and its sequence
        number now; :meth:`flush` packs it with the others of that message."""
        slots = self._slots.get(msg_id)
        if slots is None:
            slots = self._slots[msg_id] = ([], [], [], [])
        indices, voices, seqs, places = slots
        mav = voice.mav
        indices.append(index)
        voices.append(voice)
        seqs.append(mav.seq)
        mav.seq = (mav.seq + 1) & 0xFF
        places.append(len(self._frames))
        self._voices.append(voice)
        self._frames.append(None)

    def flush(self) -> None:
        """Pack the reserved frames (one :func:`~protocol.batch_codec.pack_frames` call per message) and
        send every frame of the phase, in order, each on its vehicle's voice."""
        frames = self._frames
        for msg_id, (indices, voices, seqs, places) in self._slots.items():
            for frame, place in zip(self._pack(msg_id, indices, voices, seqs), places):
                frames[place] = frame
        for voice, frame in zip(self._voices, frames):
            voice.send_bytes(frame)  # type: ignore[arg-type]  # every place is filled above
        self._voices, self._frames, self._slots = [], [], {}

    def _pack(self, msg_id: int, indices: list[int], voices: Sequence[Voice], seqs: list[int]) -> list[bytes]:
        """The frames of ``msg_id`` for the vehicles ``indices``, each with the sequence number reserved for it."""
        telemetry = self._telemetry
        fields = telemetry.local_ned_array if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED \
            else telemetry.attitude_array
        rows = np.empty((len(indices), fields.shape[1] + 1))
        rows[:, 0] = self._time_boot_ms
        rows[:, 1:] = fields[indices]
        mavs = [voice.mav for voice in voices]
        # pack_frames numbers each frame with its sender's present seq: hand it the reserved one,
        # then put back the count that frames packed since (by pymavlink, at their turn) have reached.
        present = [mav.seq for mav in mavs]
        for mav, seq in zip(mavs, seqs):
            mav.seq = seq
        try:
            return pack_frames(_CLASSES[msg_id], mavs, rows)
        finally:
            for mav, seq in zip(mavs, present):
                mav.seq = seq
