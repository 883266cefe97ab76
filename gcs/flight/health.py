"""Which vehicles of a flying formation are alive, on the fleet's own clock, and who leads.

Lost vehicles (issue #7). A vehicle is *lost* when neither a HEARTBEAT nor a position report
from it is younger than ``lost_after_s`` (default 3 s) of fleet time. Either proves it alive:
the 1 Hz heartbeat alone would flap on a lossy link (at 20 % loss two heartbeats in a row go
missing every 25 s or so) while 20-50 Hz of telemetry says the same far more surely. A lost
vehicle is inactive: it feels no force and belongs to no neighbour set (:mod:`gcs.formation.law`),
and the others fly on. It *rejoins* as soon as it is heard again; it then flies in the
formation again if it is still armed in its external mode and not released, with fresh
positions (:mod:`gcs.flight.sampling` decides that part).

Fleet time. Each vehicle stamps its telemetry with its own boot clock. When the formation
starts, each clock's offset from the leader's is taken from the vehicles' latest position
reports; fleet time is then max_j (t_j + offset_j), which keeps running as long as any vehicle
reports, so the silence of one vehicle, the leader included, is measured by the others. The
offsets are wrong by at most one report period, nothing next to a timeout of seconds.

Leader failover (the weakness the paper's conclusion names). When the leader is lost, its
positions are older than ``lost_after_s``, or it no longer flies under the ground station
(released, disarmed), the healthy vehicle with the
lowest system id leads from the next tick on: it feels the target, eq. (6)-(9), and the
members follow it, eq. (22)-(23). The new leader keeps the lead when the old one rejoins: a
lead handed back and forth would drag the formation between two vehicles.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gcs.defaults import DEFAULT_LOST_AFTER_S
from gcs.flight.vehicle import Vehicle


@dataclass(frozen=True)
class HealthEvent:
    """A change in the fleet at formation time ``t_s``: ``kind`` is "lost", "rejoined" (heard
    again and flying under the ground station), "heard" (heard again, but released or
    disarmed) or "leader" (``index`` took the lead); ``index`` is the vehicle's place in the fleet."""

    t_s: float
    kind: str
    index: int
    system_id: int | None

    def as_dict(self) -> dict[str, float | int | str | None]:
        return {"t_s": self.t_s, "event": self.kind, "vehicle": self.index, "system_id": self.system_id}

    def __str__(self) -> str:
        what = {"lost": "lost", "rejoined": "rejoined the formation", "leader": "leads the formation now",
                "heard": "heard again, but no longer flying under the ground station"}[self.kind]
        return f"t={self.t_s:.1f} s: vehicle {self.index} (system {self.system_id}) {what}"


class FleetHealth:
    """Heartbeat and position ages of every vehicle on the fleet's clock, and the current leader.

    Args:
        vehicles: the fleet, in scenario order.
        leader: index of the scenario's leader.
        lost_after_s: a vehicle silent this long (fleet time, s) is lost.
        eligible: whether vehicle i may lead (armed in its external mode, not released); default all.
    """

    def __init__(self, vehicles: Sequence[Vehicle], *, leader: int, lost_after_s: float = DEFAULT_LOST_AFTER_S,
                 eligible: Callable[[int], bool] | None = None) -> None:
        if not (math.isfinite(lost_after_s) and lost_after_s > 0):
            raise ValueError(f"lost_after_s must be a positive number of seconds, got {lost_after_s!r}")
        self.vehicles = list(vehicles)
        self.leader = leader
        self.lost_after_s = lost_after_s
        self._eligible = eligible or (lambda i: True)
        self.offsets_s = [0.0] * len(self.vehicles)  # added to each vehicle's clock to read the leader's, s
        self.lost = np.zeros(len(self.vehicles), dtype=bool)
        self.events: list[HealthEvent] = []
        self._index = {id(v): i for i, v in enumerate(self.vehicles)}

    def start(self) -> None:
        """Take each vehicle's clock offset from the leader's, from their latest position reports."""
        leader_time = self._position_time(self.leader)
        self.offsets_s = [leader_time - t if math.isfinite(t) and math.isfinite(leader_time) else 0.0
                          for t in map(self._position_time, range(len(self.vehicles)))]

    def _position_time(self, i: int) -> float:
        position = self.vehicles[i].local_position
        return position.time_s if position is not None else -math.inf

    @property
    def now_s(self) -> float:
        """Fleet time: the newest vehicle clock, each shifted onto the leader's at the start, s."""
        return max((v.time_s + off for v, off in zip(self.vehicles, self.offsets_s) if v.time_s is not None),
                   default=-math.inf)

    def clock_of(self, vehicle: Vehicle) -> float:
        """``vehicle``'s newest time on the fleet clock, s (-inf before any)."""
        t = vehicle.time_s
        return -math.inf if t is None else t + self.offsets_s[self._index[id(vehicle)]]

    def index(self, vehicle: Vehicle) -> int:
        """``vehicle``'s place in the fleet."""
        return self._index[id(vehicle)]

    def position_clock_s(self, i: int) -> float:
        """Vehicle i's latest position time on the fleet clock, s (-inf before any)."""
        return self._position_time(i) + self.offsets_s[i]

    def leader_clock_s(self) -> float:
        """The current leader's latest position time on the fleet clock, s (-inf before any)."""
        return self.position_clock_s(self.leader)

    # Each check below takes fleet time ``now_s`` (default: now): an update over the whole fleet
    # takes it once, as it is a max over the fleet (once per vehicle made an update cost N²).
    def age_s(self, i: int, now_s: float | None = None) -> float:
        """Fleet time since vehicle i's latest HEARTBEAT or position report, whichever is newer, s."""
        vehicle = self.vehicles[i]
        heard = max(-math.inf if vehicle.heartbeat_time_s is None else vehicle.heartbeat_time_s,
                    self._position_time(i))
        return (self.now_s if now_s is None else now_s) - (heard + self.offsets_s[i])

    def position_age_s(self, i: int, now_s: float | None = None) -> float:
        """Fleet time since vehicle i's latest position report, s."""
        return (self.now_s if now_s is None else now_s) - (self._position_time(i) + self.offsets_s[i])

    def alive(self, i: int, now_s: float | None = None) -> bool:
        """Whether vehicle i was heard (a heartbeat or a position) within ``lost_after_s``."""
        return self.age_s(i, now_s) < self.lost_after_s

    def can_lead(self, i: int, now_s: float | None = None) -> bool:
        """Alive, with positions younger than ``lost_after_s``, and flying under the ground station."""
        return (self.position_age_s(i, now_s) < self.lost_after_s and self.alive(i, now_s)
                and self._eligible(i))

    def leader_failed(self, now_s: float | None = None) -> bool:
        """Whether the current leader is lost or may no longer lead."""
        return not self.can_lead(self.leader, now_s)

    def update(self, t_s: float) -> list[HealthEvent]:
        """Mark lost and rejoined vehicles and fail the lead over if needed, at formation time ``t_s``.

        Returns the events of this update (also appended to :attr:`events`).
        """
        events = []
        now = self.now_s
        was_lost = self.lost.tolist()
        for i in range(len(self.vehicles)):
            lost = not self.alive(i, now)
            if lost != was_lost[i]:
                self.lost[i] = lost
                kind = "lost" if lost else "rejoined" if self._eligible(i) else "heard"
                events.append(HealthEvent(t_s, kind, i, self.vehicles[i].system_id))
        if self.leader_failed(now):
            candidates = [i for i in range(len(self.vehicles)) if self.can_lead(i, now)]
            if candidates:
                self.leader = min(candidates, key=lambda i: self.vehicles[i].system_id or 0)
                events.append(HealthEvent(t_s, "leader", self.leader, self.vehicles[self.leader].system_id))
        self.events.extend(events)
        return events
