"""What the ground station hears of the live world: every link's FOLLOW_TARGET, ADSB_VEHICLE and
GLOBAL_POSITION_INT of systems outside the formation, decoded (:mod:`gcs.environment.reports`) and
handed to the flight's :class:`gcs.environment.world.LiveWorld` on the leader's clock.

Each message is taken as the link decodes it (a subscription whose predicate does the work and
queues nothing), so the world sees every report at the point of the packet stream where the
``.tlog`` records it. Arrival time is then the fleet's clock (:attr:`gcs.flight.health.FleetHealth.now_s`,
the leader's vehicle time): no wall time in it, so ``gcs replay`` feeding the same packets in the
recorded order reproduces every track (a report is placed up to one telemetry period early, which
the filter's extrapolation at the track's speed makes good). Reports heard before the formation
starts are counted as early and not used: there is no formation clock to place them on yet.
Absurd reports are counted and dropped here (:func:`protocol.track_report.report_problem`); the
world drops jumps and duplicates.
"""
from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

from gcs.environment.reports import InvalidReport, observation_from_message
from gcs.environment.world import LiveWorld
from protocol.frames import GeoPoint
from protocol.link import Link, Message, Subscription

TRACK_MESSAGES = frozenset({"FOLLOW_TARGET", "GLOBAL_POSITION_INT", "ADSB_VEHICLE"})

logger = logging.getLogger(__name__)


class TrackListener:
    """Feeds a :class:`LiveWorld` from MAVLink messages.

    Args:
        world: where the observations go.
        origin: the geodetic origin of the fleet frame.
        clock_s: the world clock now (the fleet's clock), None before the formation starts.
    """

    def __init__(self, world: LiveWorld, *, origin: GeoPoint, clock_s: Callable[[], float | None]) -> None:
        self.world = world
        self.origin = origin
        self.clock_s = clock_s
        self.early = 0  # reports heard before the formation's clock started: nothing to place them by
        self._subscriptions: list[Subscription] = []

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

    def attach(self, links: Iterable[Link]) -> None:
        """Take every wanted message of ``links`` from now until :meth:`detach`."""
        for link in {id(link): link for link in links}.values():
            self._subscriptions.append(link.subscribe(self._offer))

    def detach(self) -> None:
        """Stop taking messages."""
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions.clear()

    def _offer(self, msg: Message) -> bool:
        if self.wants(msg):
            self.take(msg)
        return False  # taken here, as it arrives: nothing to queue
