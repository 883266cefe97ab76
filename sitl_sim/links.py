"""One vehicle on several links (``sitl-fleet --tcp-base-port``): UDP and TCP, one voice.

A :class:`LinkGroup` stands where a vehicle endpoint expects its :class:`~protocol.link.Link`:
every message is packed once, with one sequence number, and written to every link, so a
peer on UDP and a client on TCP see the same vehicle state and telemetry, as they would
from an autopilot that routes between its telemetry ports. Messages received on any of
the links reach the same endpoint (each link's ``on_message``).
"""
from __future__ import annotations

from collections.abc import Sequence

from protocol.dialect import mavlink
from protocol.link import Address, Link, Message
from protocol.link_stats import LinkStats


class LinkGroup:
    """Several open links that send as one; the first is the primary (ids, sequence, address).

    Args:
        links: the links, all packing with the same system and component id.
    """

    def __init__(self, links: Sequence[Link]) -> None:
        if not links:
            raise ValueError("LinkGroup needs at least one link")
        self.links = tuple(links)
        self.primary = self.links[0]

    def __repr__(self) -> str:
        return f"<LinkGroup {', '.join(link.name for link in self.links)}>"

    @property
    def mav(self) -> mavlink.MAVLink:
        """The packer of the primary link (its ids and sequence number)."""
        return self.primary.mav

    @property
    def stats(self) -> LinkStats:
        """The primary link's counters."""
        return self.primary.stats

    @property
    def local_address(self) -> Address:
        """The primary link's bound address."""
        return self.primary.local_address

    def send(self, msg: Message) -> None:
        """Pack ``msg`` once with the primary's ids and next sequence number; send it on every link."""
        mav = self.primary.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        self.send_bytes(buf)

    def send_bytes(self, buf: bytes) -> None:
        """Send an already packed frame on every link."""
        for link in self.links:
            link.send_bytes(buf)
