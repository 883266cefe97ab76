"""Per-link traffic statistics: counters, loss from sequence numbers, last heartbeats; and
:class:`DropReport`, how a count of dropped packets is told to the log without flooding it."""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from protocol.dialect import mavlink

SourceKey = tuple[int, int]
"""``(system id, component id)`` of a message's sender."""

_HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT

logger = logging.getLogger(__name__)


class DropReport:
    """A warning about dropped packets, at most once every ``interval_s``, never once per packet.

    The first drop is told at once; later ones are summed and told with the next drop at least
    ``interval_s`` after the last warning (what was not told yet stays in the counters the
    caller keeps, e.g. :attr:`LinkStats.foreign_drops`).

    Args:
        template: the warning, with ``{count}`` (drops since the last warning), ``{since}``
            (empty for the first, else " in the last N s") and the fields given to :meth:`count`.
        interval_s: least time between two warnings, in the clock the caller passes to :meth:`count`.
        log: the logger to warn on.
    """

    __slots__ = ("_template", "_interval_s", "_log", "_pending", "_last_s")

    def __init__(self, template: str, *, interval_s: float, log: logging.Logger = logger) -> None:
        self._template = template
        self._interval_s = interval_s
        self._log = log
        self._pending = 0
        self._last_s: float | None = None

    def count(self, now_s: float, n: int = 1, **fields: object) -> None:
        """Count ``n`` drops at time ``now_s``; warns if one is due (``fields``: the latest drop's, for the template)."""
        self._pending += n
        last = self._last_s
        if last is not None and now_s - last < self._interval_s:
            return
        since = "" if last is None else f" in the last {now_s - last:.0f} s"
        self._log.warning(self._template.format(count=self._pending, since=since, **fields))
        self._pending = 0
        self._last_s = now_s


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
    included). ``tx_packets`` / ``tx_bytes`` count the frames and bytes handed to the OS, once per
    destination (a udpin link with three peers counts three per send; frames packed into one
    datagram count one each). ``parse_errors``
    counts bad CRCs, unknown message ids, garbage runs and truncated frames;
    ``signing_rejects`` frames a signed link dropped for their signature (missing, wrong key,
    replayed; see :mod:`protocol.signing`);
    ``send_errors`` socket errors and frames dropped because the send buffer was full;
    ``callback_errors`` exceptions raised by the link's ``on_message`` callback;
    ``foreign_drops`` frames dropped because their sender's ``(sysid, compid)`` is bound to
    another address or connection (see :mod:`protocol.link`, ``bind_sources``).

    Loss follows pymavlink's rule: for each sender, a jump of the 8-bit sequence number
    from ``s`` to ``t`` counts ``(t - s - 1) mod 256`` lost packets (so a duplicate or a
    reordered packet reads as a large loss).
    """

    __slots__ = (
        "_clock",
        "callback_errors",
        "foreign_drops",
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
        self.foreign_drops = 0
        self.sources: dict[SourceKey, SourceStats] = {}
        self.last_heartbeat: dict[SourceKey, tuple[float, mavlink.MAVLink_heartbeat_message]] = {}
        self._clock = clock

    def now(self) -> float:
        """The link's clock, s."""
        return self._clock()

    def record(self, msg: mavlink.MAVLink_message, header: mavlink.MAVLink_header) -> None:
        """Account for one decoded message (called by the link for each one)."""
        key = (header.srcSystem, header.srcComponent)
        self.record_frame(key, header.seq)
        if header.msgId == _HEARTBEAT_ID:
            self.last_heartbeat[key] = (self._clock(), msg)

    def record_frame(self, key: SourceKey, seq: int) -> None:
        """Account for one received frame by its header alone: sender ``key`` and sequence number
        ``seq`` (what :meth:`record` counts of every message; the link calls it directly for the
        frames it hands over undecoded, never HEARTBEATs)."""
        self.rx_packets += 1
        source = self.sources.get(key)
        if source is None:
            self.sources[key] = SourceStats(received=1, lost=0, last_seq=seq)
        else:
            source.lost += (seq - source.last_seq - 1) & 0xFF
            source.received += 1
            source.last_seq = seq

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
