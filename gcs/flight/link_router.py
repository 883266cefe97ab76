"""One ground-station link's dispatch: each message to the vehicle that sent it, the systems nobody flies noted.

A link may carry one vehicle or hundreds (a router's port): a message goes to the vehicle
bound to its system id by one dictionary look-up, never offered to every vehicle in turn.
Autopilot HEARTBEATs from systems that are no vehicle go to the fleet while it assigns
vehicles (:mod:`gcs.flight.roster`); afterwards such a system is an :class:`OtherSystem`:
listed once, kept with the latest message of each type it sends (where an obstacle or a
traffic display can read its position), and never sent anything. One first heard after the
assignment is *late*: reported once and not flown.
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gcs.flight.roster import HeardAutopilot
from gcs.flight.telemetry import is_autopilot_heartbeat
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink
from protocol.link import Link, Message

if TYPE_CHECKING:
    from gcs.flight.raw_telemetry import RawTelemetry

logger = logging.getLogger(__name__)

SourceKey = tuple[int, int]


@dataclass(kw_only=True)
class OtherSystem:
    """An autopilot heard on a link that the formation does not fly, left alone.

    ``late``: first heard after the vehicles were assigned; ``messages``: the latest of each
    message type it sent (by name, e.g. ``"GLOBAL_POSITION_INT"``).
    """

    heard: HeardAutopilot
    late: bool
    messages: dict[str, Message] = field(default_factory=dict)


class LinkRouter:
    """``on_message`` of one ground-station link (of network ``network``, the fleet's link ``index``).

    Attributes:
        link: the link, once open.
        vehicles: system id -> the vehicle bound to it on this link.
        others: (system id, component id) -> :class:`OtherSystem`.
        heard_non_autopilots: (system id, component id) -> MAV_TYPE of HEARTBEATs that are no
            autopilot's (ground stations, cameras), for the error when no autopilot answers.
        on_autopilot: while the fleet assigns vehicles, called with every autopilot HEARTBEAT of a
            system that is no vehicle and no other system yet; None afterwards.
        on_other_message: called with (network, message) for every message of an other system.
        on_clash: called with an autopilot HEARTBEAT from a vehicle's system id but another component
            (a second autopilot with the vehicle's id), until the vehicles take off; None afterwards.
        raw: the fleet's batch decoder (:mod:`gcs.flight.raw_telemetry`) when the link hands frames raw:
            while frames wait there, a decoded message waits behind them, so that every vehicle takes
            its messages in arrival order.
    """

    def __init__(self, *, url: str, network: str, index: int,
                 on_autopilot: Callable[[HeardAutopilot], None] | None) -> None:
        self.url = url
        self.network = network
        self.index = index
        self.link: Link | None = None
        self.vehicles: dict[int, Vehicle] = {}
        self.others: dict[SourceKey, OtherSystem] = {}
        self.heard_non_autopilots: dict[SourceKey, int] = {}
        self.on_autopilot = on_autopilot
        self.on_other_message: Callable[[str, Message], None] | None = None
        self.on_clash: Callable[[HeardAutopilot], None] | None = None
        self.raw: RawTelemetry | None = None

    def __repr__(self) -> str:
        return f"<LinkRouter {self.url} {len(self.vehicles)} vehicles>"

    def __call__(self, msg: Message) -> None:
        if self.raw is not None and self.raw.defer(self, msg):
            return
        self.deliver(msg)

    def deliver(self, msg: Message) -> None:
        """Hand ``msg`` to its vehicle, or note it of an other system (see the module docstring)."""
        vehicle = self.vehicles.get(msg.get_srcSystem())
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        if vehicle is not None:
            if (msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT and key[1] != vehicle.component_id
                    and self.on_clash is not None and is_autopilot_heartbeat(msg)):
                self.on_clash(self._heard(key, msg))
            vehicle.receive(msg)
            return
        other = self.others.get(key)
        if other is not None:
            other.messages[msg.get_type()] = msg
            if self.on_other_message is not None:
                self.on_other_message(self.network, msg)
            return
        if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return
        if not is_autopilot_heartbeat(msg):
            self.heard_non_autopilots[key] = msg.type
            return
        heard = self._heard(key, msg)
        if self.on_autopilot is not None:
            self.on_autopilot(heard)
        else:
            self.add_other(heard, late=True)

    def _heard(self, key: SourceKey, heartbeat: Message) -> HeardAutopilot:
        return HeardAutopilot(network=self.network, link_index=self.index, url=self.url, origin=self.origin_of(key),
                              heartbeat=heartbeat)

    def origin_of(self, key: SourceKey) -> str:
        """Where the sender ``key`` is bound on the link: ``HOST:PORT``."""
        assert self.link is not None
        return describe_origin(self.link.bound_sources.get(key))

    def add_other(self, heard: HeardAutopilot, *, late: bool) -> None:
        """Note ``heard`` as an other system and say so once."""
        self.others[(heard.system_id, heard.component_id)] = OtherSystem(heard=heard, late=late,
                                                                         messages={"HEARTBEAT": heard.heartbeat})
        if late:
            logger.warning("%s appeared after the vehicles were assigned: not flown, left alone", heard.describe())
        else:
            logger.warning("%s is not one of the scenario's vehicles: left alone", heard.describe())

    def heartbeat_sent(self) -> None:
        """The link just carried the ground station's HEARTBEAT to every vehicle on it: each one's
        next is due a second of its own time from now (one HEARTBEAT serves them all)."""
        for vehicle in self.vehicles.values():
            vehicle.gcs_heartbeat_reached()


def describe_origin(origin: object) -> str:
    """An address ``(host, port)`` as ``HOST:PORT``; a TCP connection as its peer's address."""
    if isinstance(origin, tuple) and len(origin) >= 2:
        return f"{origin[0]}:{origin[1]}"
    transport = getattr(origin, "transport", None)
    if transport is not None:
        peer = transport.get_extra_info("peername")
        if peer:
            return f"{peer[0]}:{peer[1]}"
    return "an unknown address"
