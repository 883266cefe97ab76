"""protocol.track_report: the three track messages survive pymavlink's bytes both ways, and
what no track can use is refused with a reason."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from protocol.dialect import mavlink
from protocol.frames import GeoPoint
from protocol.track_report import (SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION, TrackReport,
                                   adsb_vehicle_message, follow_target_message, global_position_int_message,
                                   report_from_message, report_problem)

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)
SENDER_SYSID = 42


def _over_the_wire(build) -> object:
    """Pack the message ``build(mav)`` makes as system SENDER_SYSID and parse it back with pymavlink."""
    sender = mavlink.MAVLink(None, srcSystem=SENDER_SYSID, srcComponent=1)
    receiver = mavlink.MAVLink(None)
    frame = build(sender).pack(sender)
    messages = receiver.parse_buffer(frame)
    assert messages is not None and len(messages) == 1
    return messages[0]


def _report(source: str, pos_enu_m, vel_enu_mps, **kwargs) -> TrackReport:
    return TrackReport.from_enu(source=source, ident=kwargs.pop("ident", SENDER_SYSID), pos_enu_m=np.array(pos_enu_m),
                                vel_enu_mps=None if vel_enu_mps is None else np.array(vel_enu_mps), origin=ORIGIN,
                                **kwargs)


positions = st.lists(st.floats(-5000.0, 5000.0), min_size=3, max_size=3)
velocities = st.lists(st.floats(-80.0, 80.0), min_size=3, max_size=3)


@settings(max_examples=60, deadline=None)
@given(pos=positions, vel=velocities, timestamp_ms=st.integers(0, 2**40))
def test_follow_target_round_trip(pos, vel, timestamp_ms):
    sent = _report(SOURCE_FOLLOW_TARGET, pos, vel)
    heard = report_from_message(_over_the_wire(lambda mav: follow_target_message(mav, sent,
                                                                                 timestamp_ms=timestamp_ms)))
    assert heard.source == SOURCE_FOLLOW_TARGET and heard.ident == SENDER_SYSID
    assert heard.sample_time_s == pytest.approx(timestamp_ms * 1e-3)
    np.testing.assert_allclose(heard.pos_enu_m(ORIGIN), pos, atol=0.02)  # degE7 is ~1 cm
    np.testing.assert_allclose(heard.vel_enu_mps(), vel, atol=1e-4)  # float32
    assert report_problem(heard) is None


@settings(max_examples=60, deadline=None)
@given(pos=positions, vel=velocities, time_boot_ms=st.integers(0, 2**32 - 1))
def test_global_position_int_round_trip(pos, vel, time_boot_ms):
    sent = _report(SOURCE_GLOBAL_POSITION, pos, vel)
    heard = report_from_message(_over_the_wire(lambda mav: global_position_int_message(
        mav, sent, time_boot_ms=time_boot_ms, relative_alt_m=pos[2])))
    assert heard.source == SOURCE_GLOBAL_POSITION and heard.ident == SENDER_SYSID
    assert heard.sample_time_s == pytest.approx(time_boot_ms * 1e-3)
    np.testing.assert_allclose(heard.pos_enu_m(ORIGIN), pos, atol=0.02)
    np.testing.assert_allclose(heard.vel_enu_mps(), vel, atol=0.0051)  # cm/s


@settings(max_examples=60, deadline=None)
@given(pos=positions, vel=velocities, icao=st.integers(0, 2**24 - 1), age_s=st.floats(0.0, 30.0))
def test_adsb_vehicle_round_trip(pos, vel, icao, age_s):
    sent = _report(SOURCE_ADSB, pos, vel, ident=icao, age_s=age_s, callsign="N123AB")
    heard = report_from_message(_over_the_wire(lambda mav: adsb_vehicle_message(mav, sent)))
    assert heard.source == SOURCE_ADSB and heard.ident == icao and heard.callsign == "N123AB"
    assert heard.sample_time_s is None and heard.age_s == round(age_s)
    np.testing.assert_allclose(heard.pos_enu_m(ORIGIN), pos, atol=0.02)
    # Speed in cm/s along a heading in cdeg: at 80 m/s a 0.005 deg step is 7 mm/s across.
    np.testing.assert_allclose(heard.vel_enu_mps(), vel, atol=0.015)


def test_a_report_without_velocity_says_so_on_every_message():
    sent = _report(SOURCE_FOLLOW_TARGET, [10.0, 20.0, 5.0], None)
    follow = report_from_message(_over_the_wire(lambda mav: follow_target_message(mav, sent, timestamp_ms=5)))
    adsb = report_from_message(_over_the_wire(lambda mav: adsb_vehicle_message(mav, sent)))
    assert follow.vel_ned_mps is None and adsb.vel_ned_mps is None
    gpi = _over_the_wire(lambda mav: global_position_int_message(mav, sent, time_boot_ms=5, relative_alt_m=5.0))
    assert gpi.hdg == 65535  # unknown heading, as the message defines it


def test_other_messages_are_not_reports():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    assert report_from_message(mav.heartbeat_encode(2, 12, 0, 0, 3)) is None


def test_follow_target_without_the_position_bit_is_refused():
    message = _over_the_wire(lambda mav: mav.follow_target_encode(1000, 0, 473977420, 85455940, 500.0, (0, 0, 0),
                                                                  (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0), 0))
    assert "no position" in report_problem(report_from_message(message))


def test_adsb_without_valid_coordinates_is_refused():
    message = _over_the_wire(lambda mav: mav.adsb_vehicle_encode(
        0xABCDEF, 473977420, 85455940, 1, 500_000, 0, 0, 0, b"X", 1, 0, mavlink.ADSB_FLAGS_VALID_ALTITUDE, 0))
    assert "coordinates are not valid" in report_problem(report_from_message(message))


@pytest.mark.parametrize("field, value, words", [
    ("lat_deg", 91.0, "latitude"), ("lat_deg", math.nan, "latitude"), ("lon_deg", -180.5, "longitude"),
    ("alt_amsl_m", 1e6, "altitude"), ("alt_amsl_m", math.inf, "altitude"),
    ("vel_ned_mps", (0.0, math.nan, 0.0), "velocity")])
def test_absurd_reports_are_refused_with_the_field_named(field, value, words):
    good = TrackReport(source=SOURCE_GLOBAL_POSITION, ident=3, lat_deg=47.0, lon_deg=8.0, alt_amsl_m=500.0,
                       vel_ned_mps=(1.0, 0.0, 0.0), sample_time_s=1.0)
    assert report_problem(good) is None
    bad = TrackReport(**{**good.__dict__, field: value})
    assert words in report_problem(bad)
