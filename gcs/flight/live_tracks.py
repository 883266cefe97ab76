"""What the ground station hears of the live world: every link's FOLLOW_TARGET, ADSB_VEHICLE and
GLOBAL_POSITION_INT of systems outside the formation, decoded (:mod:`gcs.environment.reports`) and
handed to the flight's :class:`gcs.environment.world.LiveWorld` on the leader's clock.

Arrival time is the newest vehicle time the scenario's leader has reported when the message is
taken: the formation's clock, with no wall time in it, so that ``gcs replay`` feeding the same
packets in the recorded order reproduces every track (a report is then placed up to one
telemetry period early, which the filter's extrapolation makes good at the track's speed).
Absurd reports are counted and dropped here (:func:`protocol.track_report.report_problem`); the
world drops jumps and duplicates.
"""
from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Iterable

from gcs.environment.reports import InvalidReport, observation_from_message
from gcs.environment.world import LiveWorld
from protocol.frames import GeoPoint
from protocol.link import Link, LinkClosed, Message

TRACK_MESSAGES = frozenset({"FOLLOW_TARGET", "GLOBAL_POSITION_INT", "ADSB_VEHICLE"})
_NEVER_S = 1e9  # a subscription's wait: the task is cancelled when the flight ends

logger = logging.getLogger(__name__)


class TrackListener:
    """Feeds a :class:`LiveWorld` from MAVLink messages.

    Args:
        world: where the observations go.
        origin: the geodetic origin of the fleet frame.
        clock_s: the world clock now (the leader's newest vehicle time), None while unknown.
    """

    def __init__(self, world: LiveWorld, *, origin: GeoPoint, clock_s: Callable[[], float | None]) -> None:
        self.world = world
        self.origin = origin
        self.clock_s = clock_s
        self.early = 0  # reports heard before the leader's clock was known: nothing to place them by

    def wants(self, msg: Message) -> bool:
        """Whether ``msg`` is a track message the world may use (never a formation vehicle's own position)."""
        kind = msg.get_type()
        return kind in TRACK_MESSAGES and not (kind == "GLOBAL_POSITION_INT"
                                               and msg.get_srcSystem() in self.world.formation_system_ids)

    def take(self, msg: Message) -> str | None:
        """Decode and observe one message; returns why it was dropped, or None."""
        now = self.clock_s()
        if now is None:
            self.early += 1
            return "early"
        try:
            obs = observation_from_message(msg, self.origin)
        except InvalidReport as exc:
            self.world.count_invalid()
            logger.debug("dropped: %s", exc)
            return "invalid"
        if obs is None:
            return None
        return self.world.observe(obs, now)

    async def listen(self, links: Iterable[Link]) -> None:
        """Take every wanted message of ``links`` until cancelled (or every link closes)."""
        async with asyncio.TaskGroup() as group:
            for link in {id(link): link for link in links}.values():
                group.create_task(self._drain(link))

    async def _drain(self, link: Link) -> None:
        try:
            with link.subscribe(self.wants) as messages:
                while True:
                    self.take(await messages.get(timeout_s=_NEVER_S))
        except LinkClosed:
            return
