"""Which vehicles of a flying formation are alive, on the formation's clock, and who leads.

Lost vehicles (issue #7). A vehicle is *lost* when neither a new HEARTBEAT nor a new position
report has come from it for ``lost_after_s`` (default 3 s) of formation time. Either proves it
alive: the 1 Hz heartbeat alone would flap on a lossy link (at 20 % loss two heartbeats in a
row go missing every 25 s or so) while 20-50 Hz of telemetry says the same far more surely. A
lost vehicle is inactive: it feels no force and belongs to no neighbour set
(:mod:`gcs.formation.law`), and the others fly on. It *rejoins* as soon as it is heard
again; it then flies in the formation again if it is still armed in its external mode and not
released, with fresh positions (:mod:`gcs.flight.sampling` decides that part).

Ages by arrival, and by time stamp. Each vehicle stamps its telemetry with its own boot clock,
and separate simulations (or real vehicles) keep their own clocks, which start at different
times and, sped up, run at different rates. So a vehicle's age is not only read off its time
stamps against the others' (which a clock at another rate would age without end): it is also
the formation time since a tick first saw something new from it (:meth:`FleetHealth.update`,
once per tick), and the smaller of the two counts. A vehicle whose packets keep arriving is
never lost, however its clock runs; nor is one whose newest report is recent by its stamp
while the ground station catches up after a stall (the ticks then run back to back before the
links' backlogs are read). Replaying a log at the recorded ticks gives the same ages. Whether
the clocks run at one rate is :mod:`gcs.flight.clocks`' business.

Fleet time, for pacing the ticks (:meth:`gcs.flight.run.FormationFlight._tick_due`). When the
formation starts, each clock's offset from the leader's is taken from the vehicles' latest
position reports; fleet time is then max_j (t_j + offset_j), which keeps running as long as
any vehicle reports, so the ticks go on while the leader is silent.

Leader failover (the weakness the paper's conclusion names). When the leader is lost, its
positions are older than ``lost_after_s``, or it no longer flies under the ground station
(released, disarmed), the healthy vehicle with the lowest system id leads from the next tick
on: it feels the target, eq. (6)-(9), and the members follow it, eq. (22)-(23). A brief loss
does not move the lead for good: once the scenario's leader can lead again, its positions
never older than :data:`STALE_AFTER_S`, for ``lost_after_s`` without a break, it takes the lead
back (the hold keeps a leader on a flapping link from dragging the formation between two
vehicles). Only a leader really gone leaves it elsewhere.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gcs.defaults import DEFAULT_LOST_AFTER_S
from gcs.flight.vehicle import Vehicle

STALE_AFTER_S = 1.0  # a position older than this (formation time) leaves its vehicle inactive (gcs.flight.sampling)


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
    """Heartbeat and position ages of every vehicle by arrival, on the formation clock, and the current leader.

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
        self.scenario_leader = leader
        self.leader = leader
        self.lost_after_s = lost_after_s
        self._eligible = eligible or (lambda i: True)
        n = len(self.vehicles)
        self.offsets_s = [0.0] * n  # added to each vehicle's clock to read the leader's, s
        self.lost = np.zeros(n, dtype=bool)
        self.events: list[HealthEvent] = []
        self.t_s = 0.0  # formation time of the latest update
        self._fleet_now_s = -math.inf  # fleet time at the latest update
        self._index = {id(v): i for i, v in enumerate(self.vehicles)}
        # Arrays over the fleet (one update a tick reads every vehicle), -inf for a time not known yet:
        self._seen_heartbeat_s = np.full(n, -math.inf)  # each vehicle's heartbeat time the last update saw
        self._seen_position_s = np.full(n, -math.inf)  # ... and its position time
        self._heard_at_s = np.zeros(n)  # formation time a tick first saw something new from vehicle i
        self._position_at_s = np.zeros(n)  # ... a new position report
        self._leader_back_since_s: float | None = None  # the scenario's leader can lead again since then

    def start(self) -> None:
        """Take each vehicle's clock offset from the leader's, from their latest position reports;
        what each vehicle sent so far counts as heard at formation time 0."""
        leader_time = self._position_time(self.leader)
        self.offsets_s = [leader_time - t if math.isfinite(t) and math.isfinite(leader_time) else 0.0
                          for t in map(self._position_time, range(len(self.vehicles)))]
        self._seen_heartbeat_s, self._seen_position_s = self._heartbeat_times(), self._position_times()

    def _heartbeat_times(self) -> np.ndarray:
        """Each vehicle's latest heartbeat time on its own clock, s (-inf: none yet), (N,)."""
        return np.array([-math.inf if (t := v.heartbeat_time_s) is None else t for v in self.vehicles], dtype=float)

    def _position_times(self) -> np.ndarray:
        """Each vehicle's latest position time on its own clock, s (-inf: none yet), (N,)."""
        return np.array([-math.inf if (p := v.local_position) is None else p.time_s for v in self.vehicles],
                        dtype=float)

    def _position_time(self, i: int) -> float:
        position = self.vehicles[i].local_position
        return position.time_s if position is not None else -math.inf

    @property
    def now_s(self) -> float:
        """Fleet time: the newest vehicle clock, each shifted onto the leader's at the start, s."""
        return max((t + off for v, off in zip(self.vehicles, self.offsets_s) if (t := v.time_s) is not None),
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

    def position_clocks_s(self) -> np.ndarray:
        """Every vehicle's :meth:`position_clock_s`, (N,)."""
        return self._position_times() + np.asarray(self.offsets_s, dtype=float)

    def leader_clock_s(self) -> float:
        """The current leader's latest position time on the fleet clock, s (-inf before any)."""
        return self.position_clock_s(self.leader)

    def age_s(self, i: int) -> float:
        """How old vehicle i's newest HEARTBEAT or position is at the latest update, s: the formation
        time since a tick first saw it, or its age by time stamp on the fleet clock if that is less."""
        vehicle = self.vehicles[i]
        stamp_s = max(-math.inf if vehicle.heartbeat_time_s is None else vehicle.heartbeat_time_s,
                      self._position_time(i)) + self.offsets_s[i]
        return min(self.t_s - float(self._heard_at_s[i]), self._fleet_now_s - stamp_s)

    def position_age_s(self, i: int) -> float:
        """How old vehicle i's newest position report is at the latest update, s (as :meth:`age_s`)."""
        return min(self.t_s - float(self._position_at_s[i]), self._fleet_now_s - self.position_clock_s(i))

    def position_times_s(self) -> np.ndarray:
        """Every vehicle's latest position time on its own clock, s (-inf before any), (N,)."""
        return self._position_times()

    def position_arrivals_s(self) -> np.ndarray:
        """The formation time at which a tick first saw each vehicle's latest position report, s, (N,) (a copy)."""
        return self._position_at_s.copy()

    def alive(self, i: int) -> bool:
        """Whether vehicle i was heard (a heartbeat or a position) within ``lost_after_s``."""
        return self.age_s(i) < self.lost_after_s

    def can_lead(self, i: int) -> bool:
        """Alive, with positions younger than ``lost_after_s``, and flying under the ground station."""
        return self.position_age_s(i) < self.lost_after_s and self.alive(i) and self._eligible(i)

    def leader_failed(self) -> bool:
        """Whether the current leader is lost or may no longer lead."""
        return not self.can_lead(self.leader)

    def update(self, t_s: float) -> list[HealthEvent]:
        """Note what is new from each vehicle, mark lost and rejoined vehicles, and fail the lead over
        (or hand it back) if needed, at formation time ``t_s``.

        Returns the events of this update (also appended to :attr:`events`).
        """
        self.t_s = t_s
        self._fleet_now_s = now_s = self.now_s
        # One pass over the fleet's arrays: what age_s and alive give vehicle by vehicle.
        heartbeat, position = self._heartbeat_times(), self._position_times()
        new_position = position != self._seen_position_s
        self._position_at_s[new_position] = t_s
        self._heard_at_s[new_position | (heartbeat != self._seen_heartbeat_s)] = t_s
        self._seen_heartbeat_s, self._seen_position_s = heartbeat, position
        stamp_s = np.maximum(heartbeat, position) + np.asarray(self.offsets_s, dtype=float)
        # fmin, as min() with a NaN second (no clock yet: -inf - -inf): the arrival age counts.
        age_s = np.fmin(t_s - self._heard_at_s, now_s - stamp_s)
        lost_now = ~(age_s < self.lost_after_s)
        events = []
        for i in np.flatnonzero(lost_now != self.lost).tolist():
            lost = bool(lost_now[i])
            self.lost[i] = lost
            kind = "lost" if lost else "rejoined" if self._eligible(i) else "heard"
            events.append(HealthEvent(t_s, kind, i, self.vehicles[i].system_id))
        if self.leader_failed():
            candidates = [i for i in range(len(self.vehicles)) if self.can_lead(i)]
            if candidates:
                self._lead(min(candidates, key=lambda i: self.vehicles[i].system_id or 0), t_s, events)
        elif self.leader != self.scenario_leader:
            back = self.scenario_leader
            if not (self.can_lead(back) and self.position_age_s(back) < STALE_AFTER_S):
                self._leader_back_since_s = None
            elif self._leader_back_since_s is None:
                self._leader_back_since_s = t_s
            elif t_s - self._leader_back_since_s >= self.lost_after_s:
                self._lead(self.scenario_leader, t_s, events)
        self.events.extend(events)
        return events

    def _lead(self, i: int, t_s: float, events: list[HealthEvent]) -> None:
        self.leader = i
        self._leader_back_since_s = None
        events.append(HealthEvent(t_s, "leader", i, self.vehicles[i].system_id))
