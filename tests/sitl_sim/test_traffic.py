"""The live world's senders: their timing, their silences, what they report, and how autopilots forward ADS-B."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.formation.targets import ConstantVelocityTarget, WaypointTarget
from protocol.ardupilot import ARDUCOPTER
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, geodetic_to_enu
from protocol.px4 import PX4
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION, report_from_message
from sitl_sim.traffic import AdsbRelay, ScriptedSender, TrafficError, WorldSchedule
from sitl_sim.world import pack, sender_message, sender_packer

ORIGIN = GeoPoint(lat_deg=53.567, lon_deg=10.106, alt_m=10.0)
TICK_S = 0.025
CROSSING = ConstantVelocityTarget(pos0_m=np.array([-200.0, 100.0, 10.0]), vel_mps=np.array([7.0, 0.0, 0.0]))


def _run(schedule: WorldSchedule, duration_s: float, *, tick_s: float = TICK_S) -> list[tuple[float, object]]:
    """(time, Due) of every report over ``duration_s``, called every ``tick_s`` as the fleet's loop does."""
    out = []
    t = 0.0
    for _ in range(int(round(duration_s / tick_s)) + 1):
        out += [(t, due) for due in schedule.due(t)]
        t += tick_s
    return out


def test_a_sender_reports_at_its_rate_on_its_grid():
    sender = ScriptedSender(source=SOURCE_ADSB, ident=0xC0FFEE, script=CROSSING, rate_hz=2.0)
    times = [t for t, _ in _run(WorldSchedule([sender], ORIGIN), 10.0)]
    assert len(times) == 21  # t = 0, 0.5, ..., 10
    assert np.allclose(np.diff(times), 0.5)


def test_two_senders_keep_their_own_rates():
    slow = ScriptedSender(source=SOURCE_ADSB, ident=1, script=CROSSING, rate_hz=2.0)
    fast = ScriptedSender(source=SOURCE_GLOBAL_POSITION, ident=60, script=CROSSING, rate_hz=5.0)
    reports = _run(WorldSchedule([slow, fast], ORIGIN), 4.0)
    assert sum(d.sender is slow for _, d in reports) == 9
    assert sum(d.sender is fast for _, d in reports) == 21


def test_a_silence_sends_nothing_inside_it_and_resumes_on_the_grid():
    sender = ScriptedSender(source=SOURCE_FOLLOW_TARGET, ident=200, script=CROSSING, rate_hz=5.0,
                            silences_s=((2.0, 5.0),))
    times = np.array([t for t, _ in _run(WorldSchedule([sender], ORIGIN), 8.0)])
    assert not ((times >= 2.0 - 1e-9) & (times < 5.0 - 1e-9)).any()
    assert times[times < 2.0].max() == pytest.approx(1.8)
    assert times[times >= 5.0 - 1e-9].min() == pytest.approx(5.0)
    assert len(times) == 41 - 15


def test_a_late_call_sends_the_newest_report_once_not_a_burst():
    sender = ScriptedSender(source=SOURCE_GLOBAL_POSITION, ident=60, script=CROSSING, rate_hz=5.0)
    schedule = WorldSchedule([sender], ORIGIN)
    assert len(schedule.due(0.0)) == 1
    late = schedule.due(3.0)  # a stalled machine: 14 grid points missed
    assert len(late) == 1
    assert late[0].report.sample_time_s == pytest.approx(3.0)
    assert schedule.due(3.1) == []
    assert len(schedule.due(3.2)) == 1


def test_nothing_is_due_before_the_world_starts():
    sender = ScriptedSender(source=SOURCE_ADSB, ident=1, script=CROSSING, rate_hz=2.0)
    assert WorldSchedule([sender], ORIGIN).due(-1.0) == []


@pytest.mark.parametrize("source", [SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION])
def test_a_report_is_the_script_at_its_time_in_the_fleet_frame(source):
    turning = WaypointTarget(points_m=np.array([[0.0, 0.0, 10.0], [60.0, 0.0, 10.0], [60.0, 80.0, 10.0]]),
                             speed_mps=4.0)
    sender = ScriptedSender(source=source, ident=77, script=turning, rate_hz=5.0)
    for t, due in _run(WorldSchedule([sender], ORIGIN), 40.0):
        r = due.report
        enu = geodetic_to_enu(r.lat_deg, r.lon_deg, r.alt_amsl_m, ORIGIN)
        assert np.allclose(enu, turning.position_m(t), atol=1e-6)
        vel_enu = np.array([r.vel_ned_mps[1], r.vel_ned_mps[0], -r.vel_ned_mps[2]])
        assert np.allclose(vel_enu, turning.velocity_mps(t))
        assert r.source == source and r.ident == 77
        assert r.sample_time_s == (None if source == SOURCE_ADSB else pytest.approx(t))


@pytest.mark.parametrize("source", [SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION])
def test_a_mavlink_senders_message_decodes_to_its_report(source):
    sender = ScriptedSender(source=source, ident=150, script=CROSSING, rate_hz=5.0)
    report = WorldSchedule([sender], ORIGIN).due(12.0, sample_time_s=31.4)[0].report
    mav = sender_packer(sender)
    msg = sender_message(mav, report, origin=ORIGIN)
    decoded = M.MAVLink(None).parse_char(pack(mav, msg))
    assert decoded.get_srcSystem() == 150
    back = report_from_message(decoded)
    assert back.source == source and back.ident == 150
    assert back.sample_time_s == pytest.approx(31.4)
    enu = geodetic_to_enu(back.lat_deg, back.lon_deg, back.alt_amsl_m, ORIGIN)
    assert np.allclose(enu, CROSSING.position_m(12.0), atol=0.02)  # degE7 and mm
    assert np.allclose(back.vel_ned_mps, (0.0, 7.0, 0.0), atol=0.01)


def test_each_mavlink_sender_has_its_own_sequence():
    a = sender_packer(ScriptedSender(source=SOURCE_GLOBAL_POSITION, ident=60, script=CROSSING, rate_hz=5.0))
    b = sender_packer(ScriptedSender(source=SOURCE_GLOBAL_POSITION, ident=61, script=CROSSING, rate_hz=5.0))
    msg = M.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)
    seqs = [M.MAVLink(None).parse_char(pack(mav, msg)).get_seq() for mav in (a, a, b, a)]
    assert seqs == [0, 1, 0, 2]


@pytest.mark.parametrize("kwargs, words", [
    (dict(source="radar", ident=1), "unknown source"),
    (dict(source=SOURCE_GLOBAL_POSITION, ident=300), "system id must lie in 1..255"),
    (dict(source=SOURCE_ADSB, ident=0x1000000), "ICAO address must lie in 0..16777215"),
    (dict(source=SOURCE_ADSB, ident=5, rate_hz=0.0), "rate_hz must be a positive number"),
    (dict(source=SOURCE_ADSB, ident=5, rate_hz=math.nan), "rate_hz must be a positive number"),
    (dict(source=SOURCE_ADSB, ident=5, silences_s=((4.0, 2.0),)), "a silence must run"),
    (dict(source=SOURCE_ADSB, ident=5, callsign="TOOLONGCALL"), "at most 8 ASCII"),
])
def test_a_bad_sender_is_one_line(kwargs, words):
    kwargs = {"rate_hz": 2.0, **kwargs}
    with pytest.raises(TrafficError, match=words) as info:
        ScriptedSender(script=CROSSING, **kwargs)
    assert "\n" not in str(info.value)


def _adsb_reports(times_s, ident=0xABCDEF):
    sender = ScriptedSender(source=SOURCE_ADSB, ident=ident, script=CROSSING, rate_hz=2.0)
    schedule = WorldSchedule([sender], ORIGIN)
    return [(t, [d.report for d in schedule.due(t)]) for t in times_s]


def _relay(forwarding, duration_s, *, heard_until_s=math.inf, start_s=0.0, stream_interval_s=0.1):
    """(time, report) of what an autopilot forwards of a 2 Hz aircraft heard from ``start_s`` until
    ``heard_until_s``: PX4 as it hears, ArduCopter when its ADSB_VEHICLE stream (asked for at
    ``stream_interval_s``) is due."""
    relay = AdsbRelay(forwarding)
    sent = []
    next_stream_s = 0.0
    for t, reports in _adsb_reports(np.arange(0.0, duration_s, TICK_S)):
        relay.heard(reports if start_s <= t < heard_until_s else [], t)
        if not forwarding.streamed:
            sent += [(t, r) for r in relay.fresh()]
        elif t >= next_stream_s - 1e-9:
            next_stream_s += stream_interval_s
            report = relay.next_report(t)
            if report is not None:
                sent.append((t, report))
    return sent


def test_px4_forwards_every_adsb_report_as_it_arrives():
    sent = _relay(PX4.adsb_forwarding, 10.0)
    assert len(sent) == 20
    for t, r in sent:  # each sent in the tick it was heard, so it is the script at the time it is sent
        assert np.allclose(geodetic_to_enu(r.lat_deg, r.lon_deg, r.alt_amsl_m, ORIGIN), CROSSING.position_m(t),
                           atol=1e-6)
    assert np.allclose(np.diff([t for t, _ in sent]), 0.5)


def test_arducopter_streams_each_aircraft_once_a_second_and_keeps_it_five_seconds():
    sent = _relay(ARDUCOPTER.adsb_forwarding, 20.0, heard_until_s=10.0)
    times = np.array([t for t, _ in sent])
    assert np.allclose(np.diff(times), 1.0)  # at 1 Hz, though the receiver hears it at 2 Hz and the stream runs at 10
    assert times.max() == pytest.approx(14.0)  # heard last at 9.5 s: the last pass before it leaves at 14.5 s
    late = [r for t, r in sent if t > 10.0]
    assert len({(r.lat_deg, r.lon_deg) for r in late}) == 1  # the stored report, unchanged


def test_arducopters_first_pass_after_boot_is_followed_at_once_by_a_second():
    # As measured on ArduCopter SITL (tests/peers/test_adsb_forwarding.py): passes count from 0 s of its clock.
    times = [t for t, _ in _relay(ARDUCOPTER.adsb_forwarding, 28.0, start_s=25.0)]
    assert times[:3] == pytest.approx([25.0, 25.1, 26.1])


def test_arducopter_sends_its_list_one_aircraft_per_message():
    relay = AdsbRelay(ARDUCOPTER.adsb_forwarding)
    a = _adsb_reports([0.0], ident=1)[0][1]
    b = _adsb_reports([0.0], ident=2)[0][1]
    relay.heard(a + b, 0.0)
    assert [relay.next_report(t).ident for t in (0.0, 0.1)] == [1, 2]
    assert relay.next_report(0.2) is None
    assert relay.next_report(1.0).ident == 1


def test_arducopters_list_holds_at_most_its_list_max():
    relay = AdsbRelay(ARDUCOPTER.adsb_forwarding)
    for ident in range(1, 100):
        relay.heard(_adsb_reports([0.0], ident=ident)[0][1], 0.0)
    assert [relay.next_report(0.1 * k).ident for k in range(25)] == list(range(1, 26))
    assert relay.next_report(2.5).ident == 1  # the next pass: 26 and on were never taken
