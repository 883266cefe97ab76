"""Lock-step pacing: who holds a tick, the lead, stalled ground stations, vehicles out of control."""
from __future__ import annotations

import asyncio

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from sitl_sim.autopilot import Behaviour
from sitl_sim.fleet import FleetConfig, FleetError, SitlFleet
from sitl_sim.lockstep import LockstepGate

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
TICK_S = 0.025


def test_a_vehicle_never_sent_a_setpoint_holds_nothing():
    gate = LockstepGate(2, lead_s=TICK_S)
    assert gate.holding(10.0, [True, True]) == []


def test_a_tick_waits_for_a_setpoint_within_the_lead():
    gate = LockstepGate(2, lead_s=TICK_S)
    gate.note_setpoint(0, 1.0)
    gate.note_setpoint(1, 1.0)
    assert gate.holding(1.0, [True, True]) == []
    assert gate.holding(1.0 + TICK_S, [True, True]) == []  # one tick past: the lead allows it
    assert gate.holding(1.0 + 2 * TICK_S, [True, True]) == [0, 1]
    gate.note_setpoint(1, 1.0 + 2 * TICK_S)
    assert gate.holding(1.0 + 2 * TICK_S, [True, True]) == [0]


def test_only_gated_vehicles_hold_the_fleet():
    gate = LockstepGate(3, lead_s=TICK_S)
    for i in range(3):
        gate.note_setpoint(i, 1.0)
    assert gate.holding(5.0, [False, True, False]) == [1]


def test_a_stalled_vehicle_holds_nothing_until_its_next_setpoint():
    gate = LockstepGate(2, lead_s=TICK_S)
    gate.note_setpoint(0, 1.0)
    gate.note_setpoint(1, 1.0)
    gate.stall([0])
    gate.stall([0])  # counted once
    assert gate.stalls == 1
    assert gate.holding(2.0, [True, True]) == [1]
    gate.note_setpoint(0, 2.0)  # its ground station is back: gated again
    assert gate.holding(2.0 + 2 * TICK_S, [True, True]) == [0, 1]


def test_forgotten_setpoints_do_not_count_after_a_mode_change():
    gate = LockstepGate(1, lead_s=TICK_S)
    gate.note_setpoint(0, 1.0)
    gate.forget(0)
    assert gate.holding(9.0, [True]) == []


@pytest.mark.parametrize("kwargs", [{"lead_s": -1.0}, {"lead_s": float("nan")}, {"timeout_s": 0.0}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        LockstepGate(1, **kwargs)


def test_an_infinite_speedup_needs_lockstep():
    with pytest.raises(FleetError):
        FleetConfig(initial_positions_m=np.zeros((1, 3)), origin=ORIGIN, autopilots=("px4",), speedup=float("inf"))


def _setpoint():
    mask = 0b0000_1111_1111_1000  # position only
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, 0.0, 0.0, -5.0,
                                                           0, 0, 0, 0, 0, 0, 0, 0)


def test_the_fleet_waits_for_its_ground_station_then_goes_on_without_it():
    """In lock-step a vehicle in OFFBOARD holds the fleet until a setpoint comes, for at most the
    wall-time bound; then sim time goes on and PX4's offboard-loss failsafe takes the vehicle."""
    async def body() -> None:
        from gcs.flight.demo import free_udp_base
        config = FleetConfig(initial_positions_m=np.zeros((1, 3)), origin=ORIGIN, autopilots=("px4",),
                             base_port=free_udp_base(1), speedup=float("inf"), lockstep=True,
                             lockstep_timeout_s=0.2, boot="instant")  # armed at once
        fleet = SitlFleet(config)
        await fleet.open()
        ap = fleet.autopilots[0]
        stop = asyncio.Event()
        runner = None
        try:
            fleet._on_message(0, _setpoint())
            ap.set_mode("OFFBOARD")
            ap.arm(True, force=False)
            fleet.tick()
            assert ap.behaviour is Behaviour.EXTERNAL and ap.armed
            fleet._on_message(0, _setpoint())  # now under control: counted from here
            loop = asyncio.get_running_loop()
            wall0, sim0 = loop.time(), fleet.now_s
            runner = loop.create_task(fleet.run(stop))
            await asyncio.sleep(0.1)
            assert fleet.now_s - sim0 <= 2 * TICK_S + 1e-9  # held one tick past the setpoint
            last_setpoint_s = fleet.now_s  # the fleet is held, so this is the setpoint's sim time
            fleet._on_message(0, _setpoint())
            await asyncio.sleep(0.05)
            assert fleet.now_s - sim0 > 2 * TICK_S  # released by the setpoint ...
            held_at = fleet.now_s
            await asyncio.sleep(0.1)
            assert fleet.now_s - held_at <= 2 * TICK_S + 1e-9  # ... and held again after it
            while ap.mode == "OFFBOARD":  # no more setpoints: after 0.2 s of wall time sim time goes on
                assert loop.time() - wall0 < 10.0, "the fleet froze"
                await asyncio.sleep(0.01)
            assert fleet.gate.stalls == 1
            # the failsafe came COM_OF_LOSS_T of sim time after the last setpoint, in real time once stalled
            assert fleet.now_s - last_setpoint_s >= ap.params["COM_OF_LOSS_T"] - 1e-9
            stalled_sim_s = fleet.now_s - last_setpoint_s - 2 * TICK_S
            assert loop.time() - wall0 >= 0.2 + stalled_sim_s - 0.1
        finally:
            stop.set()
            if runner is not None:
                await runner
            await fleet.close()
    asyncio.run(body())


def test_a_setpoint_counts_for_the_position_report_it_answers():
    """The answers to the reports of time T act from T: a setpoint that arrives a tick after a position
    report counts for that report, so the fleet waits at the next report for its answer instead of
    running a tick past it; with no report in the last tick a setpoint counts from its arrival."""
    async def body() -> None:
        from gcs.flight.demo import free_udp_base
        streams = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0}
        fleet = SitlFleet(FleetConfig(initial_positions_m=np.zeros((1, 3)), origin=ORIGIN, autopilots=("px4",),
                                      base_port=free_udp_base(1), speedup=float("inf"), lockstep=True,
                                      streams_hz=streams, boot="instant"))  # armed at once
        await fleet.open()
        try:
            ap, endpoint, gate = fleet.autopilots[0], fleet.endpoints[0], fleet.gate
            fleet._on_message(0, _setpoint())
            ap.set_mode("OFFBOARD")
            ap.arm(True, force=False)
            for _ in range(3):  # past the first tick, which sends every stream
                fleet.tick()
            while endpoint.streams.position_report_s != fleet.now_s:  # 20 Hz reports on 40 Hz ticks
                fleet.tick()
            report_s = fleet.now_s
            fleet._on_message(0, _setpoint())
            assert gate.setpoint_s[0] == report_s
            fleet.tick()
            assert endpoint.streams.position_report_s == report_s  # no report on this tick
            fleet._on_message(0, _setpoint())  # late, but still the answer to report_s
            assert gate.setpoint_s[0] == report_s
            fleet.tick()
            assert endpoint.streams.position_report_s == fleet.now_s == pytest.approx(report_s + 2 * TICK_S)
            assert gate.holding(fleet.now_s, fleet._gated()) == [0]  # waits for the answer to this report
            endpoint.on_message(M.MAVLink_command_long_message(  # position reports off
                1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1, 0, 0, 0, 0, 0))
            fleet.tick()
            fleet.tick()
            fleet._on_message(0, _setpoint())
            assert gate.setpoint_s[0] == fleet.now_s
        finally:
            await fleet.close()
    asyncio.run(body())
