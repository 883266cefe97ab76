"""gcs.flight.setpoints without sockets: the setpoint-gap report a falling-behind ground station gives,
in the log and as data."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from gcs.flight.events import SetpointGapWarning
from gcs.flight.fleet import Fleet
from gcs.flight.vehicle import Vehicle
from protocol.frames import GeoPoint


class _Link:
    def __init__(self) -> None:
        self.sent = []

    def send(self, msg) -> None:
        self.sent.append(msg)


def _vehicle(timeout_s: float | None, system_id: int = 7, port: int = 14540) -> Vehicle:
    vehicle = Vehicle(f"udpout:127.0.0.1:{port}", fleet_origin=GeoPoint(53.567, 10.106, 10.0))
    vehicle.link = _Link()
    vehicle.system_id, vehicle.component_id = system_id, 1
    vehicle.setpoint_timeout_s = timeout_s
    return vehicle


def _send_at(vehicle: Vehicle, times_s: list[float]) -> None:
    for t in times_s:
        vehicle.clock.time_s = t
        vehicle.setpoints.send_local_ned(np.zeros((3, 3)))


def test_a_steady_stream_reports_nothing_and_tracks_the_longest_gap(caplog):
    vehicle = _vehicle(1.0)
    with caplog.at_level(logging.WARNING, logger="gcs.flight.setpoints"):
        _send_at(vehicle, [k * 0.05 for k in range(100)])
    assert not caplog.records
    assert abs(vehicle.setpoints.longest_gap_s - 0.05) < 1e-9
    assert vehicle.setpoints.sent == 100
    assert vehicle.setpoints.gap_warnings == []


def test_gaps_near_then_past_the_timeout_are_reported_once_each(caplog):
    vehicle = _vehicle(1.0)
    with caplog.at_level(logging.WARNING, logger="gcs.flight.setpoints"):
        _send_at(vehicle, [0.0, 0.05, 0.7, 0.75, 1.4, 1.45, 2.7, 2.75, 5.0])
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2
    assert "system 7" in messages[0] and "0.65 s" in messages[0] and "close to its 1 s" in messages[0]
    assert "1.25 s" in messages[1] and "beyond its 1 s" in messages[1]


def test_the_reported_gaps_are_recorded_as_warnings():
    vehicle = _vehicle(1.0)
    _send_at(vehicle, [0.0, 0.05, 0.7, 0.75, 1.4, 1.45, 2.7, 2.75, 5.0])
    name = "udpout:127.0.0.1:14540 (system 7)"
    assert vehicle.setpoints.gap_warnings == [
        SetpointGapWarning(system_id=7, vehicle=name, gap_s=pytest.approx(0.65), timeout_s=1.0, beyond_timeout=False),
        SetpointGapWarning(system_id=7, vehicle=name, gap_s=pytest.approx(1.25), timeout_s=1.0, beyond_timeout=True),
    ]


def test_a_fleet_keeps_its_vehicles_warnings_in_the_order_they_came():
    early, late = _vehicle(1.0, 7, 14540), _vehicle(3.0, 8, 14541)
    _send_at(early, [0.0, 0.6])  # before it joins the fleet: kept
    fleet = Fleet([early, late])
    _send_at(late, [0.0, 2.0])
    _send_at(early, [0.65, 2.0])
    assert [(w.system_id, w.beyond_timeout) for w in fleet.setpoint_gap_warnings] == [(7, False), (8, False), (7, True)]


def test_without_a_known_timeout_only_the_gap_is_kept(caplog):
    vehicle = _vehicle(None)
    with caplog.at_level(logging.WARNING, logger="gcs.flight.setpoints"):
        _send_at(vehicle, [0.0, 3.0])
    assert not caplog.records and vehicle.setpoints.longest_gap_s == 3.0
    assert vehicle.setpoints.gap_warnings == []
