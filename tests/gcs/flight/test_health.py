"""Lost vehicles and leader failover by arrival on the formation clock (gcs.flight.health), with vehicles faked as plain state."""
from __future__ import annotations

from dataclasses import dataclass

import pytest

from gcs.flight.health import FleetHealth
from gcs.flight.telemetry import LocalPosition


@dataclass
class FakeVehicle:
    system_id: int
    boot_offset_s: float = 0.0  # this vehicle's clock reads true time + boot_offset_s
    time_s: float | None = None
    heartbeat_time_s: float | None = None
    local_position: LocalPosition | None = None

    def report(self, true_s: float, *, heartbeat: bool = True, position: bool = True) -> None:
        t = true_s + self.boot_offset_s
        self.time_s = t
        if position:
            self.local_position = LocalPosition(time_s=t, pos_ned_m=None, vel_ned_mps=None)
        if heartbeat:
            self.heartbeat_time_s = t


def fly(vehicles, health, start_s, end_s, *, silent=(), heartbeat_only=(), step_s=0.05):
    """Every vehicle not in ``silent`` reports every step; returns the events of every update."""
    events = []
    t = start_s
    while t <= end_s + 1e-9:
        for v in vehicles:
            if v.system_id not in silent:
                v.report(t, position=v.system_id not in heartbeat_only)
        events += [(e.kind, e.system_id) for e in health.update(t)]
        t += step_s
    return events


def fleet(n=4, leader=0, **kwargs):
    # Clocks booted at different times, as real autopilots are.
    vehicles = [FakeVehicle(system_id=10 + i, boot_offset_s=100.0 * i) for i in range(n)]
    for v in vehicles:
        v.report(0.0)
    health = FleetHealth(vehicles, leader=leader, **kwargs)
    health.start()
    return vehicles, health


def test_clock_offsets_put_every_vehicle_on_the_leaders_clock():
    vehicles, health = fleet(leader=1)
    assert health.offsets_s == pytest.approx([100.0, 0.0, -100.0, -200.0])
    fly(vehicles, health, 0.0, 2.0)
    assert health.now_s == pytest.approx(102.0)
    assert [health.age_s(i) for i in range(4)] == pytest.approx([0.0] * 4, abs=1e-9)


def test_a_silent_vehicle_is_lost_after_the_timeout_and_rejoins_when_heard_again():
    vehicles, health = fleet()
    events = fly(vehicles, health, 0.0, 10.0)
    assert events == []
    events = fly(vehicles, health, 10.05, 12.9, silent={12})
    assert events == [] and not health.lost.any()
    events = fly(vehicles, health, 12.95, 13.2, silent={12})  # 3 s after its last report, on the others' clocks
    assert events == [("lost", 12)] and health.lost.tolist() == [False, False, True, False]
    events = fly(vehicles, health, 13.25, 15.0)
    assert events == [("rejoined", 12)] and not health.lost.any()


def test_a_heartbeat_alone_keeps_a_vehicle_alive_but_not_leading():
    vehicles, health = fleet()
    events = fly(vehicles, health, 0.0, 5.0, heartbeat_only={10})
    assert ("lost", 10) not in events
    assert events == [("leader", 11)]  # its positions are 3 s old: it cannot lead
    assert health.leader == 1


def test_the_lowest_healthy_system_id_takes_the_lead_and_keeps_it():
    vehicles, health = fleet(n=5, leader=2)
    events = fly(vehicles, health, 0.0, 4.0, silent={12})
    assert events == [("lost", 12), ("leader", 10)]
    assert health.leader == 0
    # The new leader is lost too: the next lowest system id.
    events = fly(vehicles, health, 4.05, 8.0, silent={10, 12})
    assert events == [("lost", 10), ("leader", 11)]


def test_a_brief_loss_of_the_leader_does_not_move_the_lead_for_good():
    vehicles, health = fleet(n=4, leader=2)
    assert fly(vehicles, health, 0.0, 4.0, silent={12}) == [("lost", 12), ("leader", 10)]
    # Back, but on a flapping link (gaps over a second): the lead waits for 3 s without one.
    assert fly(vehicles, health, 4.05, 5.5) == [("rejoined", 12)]
    assert fly(vehicles, health, 5.55, 6.8, silent={12}) == []
    assert fly(vehicles, health, 6.85, 8.5) == []
    assert health.leader == 0
    assert fly(vehicles, health, 8.55, 12.0) == [("leader", 12)] and health.leader == 2
    assert health.events[-1].t_s == pytest.approx(6.85 + 3.0, abs=0.06)


def test_a_vehicle_whose_packets_keep_coming_is_never_lost_whatever_its_clock():
    """Separate simulations keep their own clocks: here one runs at 0.7x the others' rate and one
    at 1.4x, from boots 100 s apart; each sends every 50 ms of wall time."""
    vehicles, health = fleet(n=3)
    rates = {10: 1.0, 11: 0.7, 12: 1.4}
    events = []
    for k in range(1, 400):
        wall_s = 0.05 * k
        for v in vehicles:
            v.report(wall_s * rates[v.system_id])
        events += health.update(0.05 * k)
    assert events == [] and not health.lost.any() and health.leader == 0


def test_a_leader_that_no_longer_flies_under_the_gcs_hands_over():
    released = set()
    vehicles = [FakeVehicle(system_id=i + 1) for i in range(3)]
    for v in vehicles:
        v.report(0.0)
    health = FleetHealth(vehicles, leader=0, eligible=lambda i: i not in released)
    health.start()
    assert fly(vehicles, health, 0.0, 1.0) == []
    released.add(0)
    assert fly(vehicles, health, 1.05, 1.1) == [("leader", 2)]
    # The released old leader (system 1), silent and heard again, is heard, not back in the formation.
    assert fly(vehicles, health, 1.15, 5.0, silent={1}) == [("lost", 1)]
    assert fly(vehicles, health, 5.05, 5.1) == [("heard", 1)]


def test_no_candidate_keeps_the_leader():
    vehicles, health = fleet(n=2)
    events = fly(vehicles, health, 0.0, 5.0, silent={10, 11})
    assert events == [("lost", 10), ("lost", 11)] and health.leader == 0


def test_bad_timeout_is_refused():
    with pytest.raises(ValueError, match="lost_after_s"):
        FleetHealth([], leader=0, lost_after_s=0.0)
