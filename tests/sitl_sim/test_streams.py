"""The stream schedule without a link: phases on the sim clock, intervals set and restored, groups."""
from __future__ import annotations

import numpy as np
import pytest

from protocol.ardupilot import ARDUCOPTER
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from sitl_sim.autopilot import make_autopilot
from sitl_sim.battery import Battery
from sitl_sim.param_table import ParameterTable
from sitl_sim.streams import StreamSchedule, aligned_due
from sitl_sim.telemetry import FleetTelemetry, VehicleTelemetry

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
LPN = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED


def _schedule(now: list[float]) -> tuple[StreamSchedule, list[str], FleetTelemetry, ParameterTable]:
    ap = make_autopilot("ardupilot", system_id=1, home_enu_m=np.zeros(3))
    telemetry = VehicleTelemetry(autopilot=ap, home=ORIGIN, home_enu_m=np.zeros(3), battery=Battery())
    said: list[str] = []
    schedule = StreamSchedule(defaults_s=ARDUCOPTER.default_intervals_s, builders=telemetry.builders,
                              clock=lambda: now[0], say=said.append, stream_groups=ARDUCOPTER.stream_groups)
    ap.params.on_change(schedule.set_group_rate_from_param)
    fleet = FleetTelemetry(state=np.zeros((1, 12)), thrust_n=np.zeros(1), home_enu_m=np.zeros((1, 3)), origin=ORIGIN)
    return schedule, said, fleet, ap.params


def test_aligned_due_keeps_the_phase_on_the_sim_clock():
    assert aligned_due(0.0, 0.05) == 0.0
    assert aligned_due(0.012, 0.05) == pytest.approx(0.05)
    assert aligned_due(0.05 + 1e-9, 0.05) == pytest.approx(0.05)  # a rounding error late is still on time


def test_an_interval_is_set_stopped_and_restored_to_the_default():
    now = [1.01]
    schedule, said, fleet, _ = _schedule(now)
    assert schedule.set_interval(LPN, 50_000) == M.MAV_RESULT_ACCEPTED
    assert schedule.intervals_s[LPN] == pytest.approx(0.05)
    sent: list[str] = []
    schedule.send_due(1.05, fleet.row(0), lambda msg: sent.append(msg.get_type()))
    assert sent == ["HEARTBEAT", "LOCAL_POSITION_NED"] and schedule.position_report_s == 1.05
    assert schedule.set_interval(LPN, -1) == M.MAV_RESULT_ACCEPTED and LPN not in schedule.intervals_s
    assert schedule.set_interval(M.MAVLINK_MSG_ID_HEARTBEAT, 0) == M.MAV_RESULT_ACCEPTED
    assert schedule.intervals_s[M.MAVLINK_MSG_ID_HEARTBEAT] == 1.0
    assert schedule.set_interval(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 1e6) == M.MAV_RESULT_DENIED and said


def test_request_data_stream_sets_the_group_parameter_and_its_rate():
    now = [0.0]
    schedule, _, _, table = _schedule(now)
    schedule.request_data_stream(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_POSITION, 20, 1), table)
    assert table["SR0_POSITION"] == 20 and schedule.intervals_s[LPN] == pytest.approx(0.05)


def test_firmware_streams_send_px4s_own_default_rates_within_the_loop_rate():
    from collections import Counter

    from protocol.px4 import PX4
    from sitl_sim.fleet import DEFAULT_LOOP_HZ

    now = [0.0]
    ap = make_autopilot("px4", system_id=1, home_enu_m=np.zeros(3))
    telemetry = VehicleTelemetry(autopilot=ap, home=ORIGIN, home_enu_m=np.zeros(3), battery=Battery())
    schedule = StreamSchedule(defaults_s=PX4.firmware_intervals_s, builders=telemetry.builders,
                              clock=lambda: now[0], say=lambda text: None, stream_groups=())
    fleet = FleetTelemetry(state=np.zeros((1, 12)), thrust_n=np.zeros(1), home_enu_m=np.zeros((1, 3)), origin=ORIGIN)
    counts: Counter[str] = Counter()
    ticks = int(10 * DEFAULT_LOOP_HZ)
    for k in range(ticks):
        now[0] = k / DEFAULT_LOOP_HZ
        schedule.send_due(now[0], fleet.row(0), lambda msg: counts.update((msg.get_type(),)))
    rates = {name: n / 10.0 for name, n in counts.items()}
    # PX4 mavlink_main.cpp MAVLINK_MODE_ONBOARD; ATTITUDE (100 Hz) and GLOBAL_POSITION_INT (50 Hz) at most one a tick.
    assert rates["SYS_STATUS"] == rates["EXTENDED_SYS_STATE"] == 5.0
    assert rates["GPS_RAW_INT"] == 8.0 and rates["VFR_HUD"] == rates["POSITION_TARGET_LOCAL_NED"] == 10.0
    assert rates["LOCAL_POSITION_NED"] == pytest.approx(30.0, abs=0.2)
    assert rates["ATTITUDE"] == rates["GLOBAL_POSITION_INT"] == DEFAULT_LOOP_HZ
    assert "GPS_GLOBAL_ORIGIN" not in rates
