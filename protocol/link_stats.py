"""Per-link traffic statistics: counters, loss from sequence numbers, last heartbeats."""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from protocol.dialect import mavlink

SourceKey = tuple[int, int]
"""``(system id, component id)`` of a message's sender."""

_HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT


@dataclass(slots=True)
class SourceStats:
    """What one sender ``(sysid, compid)`` delivered on a link."""

    received: int
    lost: int
    last_seq: int

    def loss_fraction(self) -> float:
        """Lost / (lost + received), 0.0 before anything was received."""
        total = self.received + self.lost
        return self.lost / total if total else 0.0


class LinkStats:
    """Counters of one link; every field is a plain attribute, read it directly.

    ``rx_packets`` counts decoded messages, ``rx_bytes`` every byte received (garbage
    included). ``tx_packets`` / ``tx_bytes`` count what was handed to the OS, once per
    destination (a udpin link with three peers counts three per send). ``parse_errors``
    counts bad CRCs, unknown message ids, garbage runs and truncated frames;
    ``signing_rejects`` frames a signed link dropped for their signature (missing, wrong key,
    replayed; see :mod:`protocol.signing`);
    ``send_errors`` socket errors and frames dropped because the send buffer was full;
    ``callback_errors`` exceptions raised by the link's ``on_message`` callback.

    Loss follows pymavlink's rule: for each sender, a jump of the 8-bit sequence number
    from ``s`` to ``t`` counts ``(t - s - 1) mod 256`` lost packets (so a duplicate or a
    reordered packet reads as a large loss).
    """

    __slots__ = (
        "_clock",
        "callback_errors",
        "last_heartbeat",
        "parse_errors",
        "rx_bytes",
        "rx_packets",
        "send_errors",
        "signing_rejects",
        "sources",
        "tx_bytes",
        "tx_packets",
    )

    def __init__(self, clock: Callable[[], float]) -> None:
        self.rx_packets = 0
        self.tx_packets = 0
        self.rx_bytes = 0
        self.tx_bytes = 0
        self.parse_errors = 0
        self.send_errors = 0
        self.callback_errors = 0
        self.signing_rejects = 0
        self.sources: dict[SourceKey, SourceStats] = {}
        self.last_heartbeat: dict[SourceKey, tuple[float, mavlink.MAVLink_heartbeat_message]] = {}
        self._clock = clock

    def record(self, msg: mavlink.MAVLink_message, header: mavlink.MAVLink_header) -> None:
        """Account for one decoded message (called by the link for each one)."""
        self.rx_packets += 1
        key = (header.srcSystem, header.srcComponent)
        source = self.sources.get(key)
        if source is None:
            self.sources[key] = SourceStats(received=1, lost=0, last_seq=header.seq)
        else:
            source.lost += (header.seq - source.last_seq - 1) & 0xFF
            source.received += 1
            source.last_seq = header.seq
        if header.msgId == _HEARTBEAT_ID:
            self.last_heartbeat[key] = (self._clock(), msg)

    @property
    def lost_packets(self) -> int:
        """Packets missing from the sequence numbers, summed over all senders."""
        return sum(source.lost for source in self.sources.values())

    def loss_fraction(self, source: SourceKey | None = None) -> float:
        """Lost / (lost + received) for one sender, or for all when ``source`` is None."""
        if source is not None:
            stats = self.sources.get(source)
            return stats.loss_fraction() if stats is not None else 0.0
        lost = self.lost_packets
        total = lost + sum(s.received for s in self.sources.values())
        return lost / total if total else 0.0

    def heartbeat_age_s(self, sysid: int, compid: int) -> float:
        """Seconds (of the link's clock) since that sender's last HEARTBEAT; inf if never."""
        entry = self.last_heartbeat.get((sysid, compid))
        return self._clock() - entry[0] if entry is not None else math.inf
