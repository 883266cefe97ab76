"""gcs.flight.setpoints without sockets: the setpoint-gap report a falling-behind ground station gives,
in the log and as data; the setpoint forms as sitl-fleet decodes them."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from gcs.defaults import SETPOINT_FORMS
from gcs.flight.events import SetpointGapWarning
from gcs.flight.fleet import Fleet
from gcs.flight.setpoints import POSITION_ONLY_TYPE_MASK, SETPOINT_TYPE_MASK, SETPOINT_TYPE_MASKS, setpoint_form
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink
from protocol.frames import GeoPoint, used_fields
from sitl_sim.setpoints import local_target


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


def _decoded(msg):
    """What sitl-fleet makes of a sent setpoint: packed and parsed by pymavlink, decoded by its autopilot."""
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    (parsed,) = codec.parse_buffer(msg.pack(codec))
    return local_target(parsed, used_fields(parsed.type_mask), np.zeros(3),
                        lambda: pytest.fail("a local NED setpoint needs no vehicle state"))


# One setpoint in local NED: 3 m north, 4 m east, 10 m up; moving north-east; accelerating down.
_ROWS = [[3.0, 4.0, -10.0], [0.5, 0.25, 0.0], [0.0, 0.0, 0.1]]


def test_the_full_form_is_decoded_with_velocity_and_acceleration_feed_forward():
    vehicle = _vehicle(1.0)
    vehicle.setpoints.send_local_ned(_ROWS)
    (msg,) = vehicle.link.sent
    target = _decoded(msg)
    np.testing.assert_allclose(target.pos_m, [4.0, 3.0, 10.0])  # ENU
    np.testing.assert_allclose(target.vel_mps, [0.25, 0.5, 0.0])
    np.testing.assert_allclose(target.acc_mps2, [0.0, 0.0, -0.1])
    assert target.yaw_rad is None and target.yaw_rate_radps is None


def test_the_position_form_is_decoded_as_a_position_alone():
    vehicle = _vehicle(1.0)
    vehicle.setpoints.form = "position"
    vehicle.setpoints.send_local_ned(_ROWS)
    (msg,) = vehicle.link.sent
    assert msg.type_mask == POSITION_ONLY_TYPE_MASK == 0x0DF8  # the mask the frames module documents
    assert (msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz) == (0.0,) * 6
    target = _decoded(msg)
    np.testing.assert_allclose(target.pos_m, [4.0, 3.0, 10.0])
    assert target.vel_mps is None and target.acc_mps2 is None  # the autopilot regulates with zero desired velocity
    assert target.problem() is None  # and takes it


def test_a_streamed_climb_keeps_its_velocity_in_the_position_form():
    vehicle = _vehicle(1.0)
    vehicle.setpoints.form = "position"
    vehicle.setpoints.stream(lambda t_s: (np.zeros(3), np.array([0.0, 0.0, 1.0]), np.zeros(3)))
    vehicle.clock.time_s = 1.0
    vehicle.setpoints.send_from_source_if_due(1.0, np.zeros(3))
    (msg,) = vehicle.link.sent
    assert msg.type_mask == SETPOINT_TYPE_MASK
    np.testing.assert_allclose(_decoded(msg).vel_mps, [0.0, 0.0, 1.0])


def test_the_form_is_read_back_from_its_mask_and_an_unknown_form_is_refused():
    assert [setpoint_form(SETPOINT_TYPE_MASKS[f]) for f in SETPOINT_FORMS] == list(SETPOINT_FORMS)
    assert setpoint_form(0) is None
    with pytest.raises(ValueError, match="full, position"):
        _vehicle(1.0).setpoints.form = "velocity"  # type: ignore[assignment]
