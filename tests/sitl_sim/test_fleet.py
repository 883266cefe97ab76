"""The fleet loop without a ground station: telemetry built for all vehicles at once, the order a tick sends
it in, setpoint accounting, CLI."""
from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic, enu_to_ned, euler_enu_to_ned
from sitl_sim.cli import build_parser
from sitl_sim.telemetry import FleetTelemetry
from sitl_sim.fleet import FleetConfig, SetpointStream, SitlFleet

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def test_fleet_telemetry_equals_the_per_vehicle_conversions():
    rng = np.random.default_rng(3)
    n = 40
    state = rng.normal(0.0, 1.0, (n, 12)) * [50, 50, 10, 0.3, 0.3, 3, 5, 5, 2, 1, 1, 1]
    home = rng.uniform(-100, 100, (n, 3))
    tel = FleetTelemetry(state=state, thrust_n=rng.uniform(0, 20, n), home_enu_m=home, origin=ORIGIN)
    for i in range(n):
        s = tel.row(i)
        n_, e, d, vn, ve, vd = tel.local_ned[i]
        np.testing.assert_allclose([n_, e, d], enu_to_ned(s.pos_m - home[i]), rtol=0, atol=1e-12)
        np.testing.assert_allclose([vn, ve, vd], enu_to_ned(s.vel_mps), rtol=0, atol=1e-12)
        roll, pitch, yaw, p, q, r = tel.attitude[i]
        phi, theta, psi = s.euler_rad
        wrapped = (math.pi / 2 - psi + math.pi) % (2 * math.pi) - math.pi  # NED yaw from north, clockwise
        assert (roll, pitch) == (phi, -theta) and yaw == pytest.approx(wrapped, abs=1e-12)
        assert tuple(map(float, euler_enu_to_ned(s.euler_rad))) == (roll, pitch, yaw)
        assert (p, q, r) == (s.rates_radps[0], -s.rates_radps[1], -s.rates_radps[2])
        assert tel.heading_cdeg[i] == int(round(math.degrees(yaw) * 100)) % 36000
        lat, lon, alt = enu_to_geodetic(s.pos_m, ORIGIN)
        assert abs(tel.geodetic[0][i] - round(float(lat) * 1e7)) <= 1
        assert abs(tel.geodetic[1][i] - round(float(lon) * 1e7)) <= 1
        assert tel.geodetic[2][i] == pytest.approx(float(alt), abs=1e-6)
        speed, cog = tel.ground
        assert speed[i] == pytest.approx(math.hypot(s.vel_mps[0], s.vel_mps[1]))
        assert tel.on_ground[i] == bool(state[i, 2] <= 0.0)


@pytest.mark.parametrize("codec", ["batch", "pymavlink"])
def test_a_tick_sends_every_vehicles_position_report_before_anyones_other_streams(codec):
    """The ground station's control tick waits for the reports, so they go out first; each vehicle's
    HEARTBEAT before its report (who it is), and a STATUSTEXT before the HEARTBEAT showing its mode."""
    names = {cls.id: cls.msgname for cls in M.mavlink_map.values()}

    async def body() -> list[tuple[int, str]]:
        from gcs.flight.demo import free_udp_base
        streams = {M.MAVLINK_MSG_ID_HEARTBEAT: 20.0, M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
                   M.MAVLINK_MSG_ID_SYS_STATUS: 20.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0}
        fleet = SitlFleet(FleetConfig(initial_positions_m=np.array([[0.0, 0, 0], [30, 0, 0], [60, 0, 0]]),
                                      origin=ORIGIN, autopilots=("px4",) * 3, base_port=free_udp_base(3),
                                      streams_hz=streams, codec=codec))
        await fleet.open()
        sent: list[tuple[int, str]] = []
        try:
            for endpoint in fleet.endpoints:  # what reaches the socket, packed by either codec
                endpoint.link._write = lambda buf, sysid=endpoint.sysid: sent.append(
                    (sysid, names[int.from_bytes(buf[7:10], "little")]))
            fleet.tick()
            sent.clear()
            fleet.tick()  # 40 Hz ticks, 20 Hz streams: this one sends, the next one does not
            fleet.tick()
            fleet.autopilots[1].say(M.MAV_SEVERITY_INFO, "something happened")
            fleet.tick()
        finally:
            await fleet.close()
        return sent

    sent = asyncio.run(body())
    report = ["HEARTBEAT", "LOCAL_POSITION_NED"]
    rest = ["SYS_STATUS", "ATTITUDE"]
    first = [(sysid, name) for sysid in (1, 2, 3) for name in report]
    then = [(sysid, name) for sysid in (1, 2, 3) for name in rest]
    assert sent[:6] == first and sorted(sent[6:12]) == sorted(then)  # the tick with nothing to say
    third = sent[12:]
    assert third[:7] == first[:2] + [(2, "STATUSTEXT")] + first[2:]
    assert sorted(third[7:]) == sorted(then)


def test_physical_state_rows_are_copies():
    state = np.zeros((2, 12))
    tel = FleetTelemetry(state=state, thrust_n=np.zeros(2), home_enu_m=np.zeros((2, 3)), origin=ORIGIN)
    tel.row(1).pos_m[:] = 5.0
    assert not state.any()


def test_setpoint_stream_rate_and_longest_gap():
    stream = SetpointStream()
    assert stream.rate_hz is None
    for t in [0.0, 0.05, 0.1, 0.4, 0.45]:
        stream.add(t)
    assert stream.count == 5
    assert stream.rate_hz == pytest.approx(4 / 0.45)
    assert stream.longest_gap_s == pytest.approx(0.3)


def test_setpoint_stream_fed_until_the_fleets_last_setpoint():
    # Fed at 20 Hz for 20 s while the others were fed for 60 s: over the fleet's window the rate
    # and the gap show the vehicle stopped, its own first-to-last rate does not.
    stream = SetpointStream()
    for k in range(401):
        stream.add(k * 0.05)
    assert stream.rate_hz == pytest.approx(20.0)
    assert stream.rate_until_hz(20.0) == pytest.approx(20.0)
    assert stream.rate_until_hz(60.0) == pytest.approx(400 / 60.0)
    assert stream.longest_gap_until_s(60.0) == pytest.approx(40.0)
    assert stream.longest_gap_until_s(20.0) == pytest.approx(0.05)


def test_stream_and_shard_options():
    args = build_parser().parse_args(["--scenario", "paper-seven", "--shard", "1/2", "--stream", "heartbeat=1",
                                      "--stream", "LOCAL_POSITION_NED=20"])
    assert args.shard == (1, 2)
    assert dict(args.stream) == {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0}


@pytest.mark.parametrize("argv", [["--stream", "NOT_A_MESSAGE=1"], ["--stream", "ATTITUDE=0"],
                                  ["--stream", "ATTITUDE"], ["--shard", "2/2"], ["--shard", "a/b"]])
def test_bad_stream_and_shard_options_are_one_line_errors(argv, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(argv)
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_scheduled_outage_and_kill():
    import asyncio
    import socket

    from gcs.flight.demo import free_udp_base
    from sitl_sim.fleet import FleetConfig, Fault, SitlFleet

    async def body():
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0))
        sink.setblocking(False)
        config = FleetConfig(initial_positions_m=np.array([[0.0, 0, 0], [10.0, 0, 0]]), origin=ORIGIN,
                             autopilots=("px4", "px4"), base_port=free_udp_base(2),
                             outs=(f"udp:127.0.0.1:{sink.getsockname()[1]}",),
                             faults=(Fault("outage", 1, 0.5, 1.0), Fault("kill", 2, 1.0)))
        fleet = SitlFleet(config)
        await fleet.open()
        try:
            sent = []
            for _ in range(round(2.0 / fleet.dt_s)):  # 2 s of sim time
                fleet.tick()
                sent.append([link.stats.tx_packets for link in fleet.links])
                await asyncio.sleep(0)
            ticks = lambda t: round(t / fleet.dt_s) - 1
            # Vehicle 1 is silent from 0.5 s to 1 s and speaks again after; vehicle 2 stops at 1 s.
            assert sent[ticks(0.5)][0] == sent[ticks(1.0) - 1][0] < sent[-1][0]
            assert sent[ticks(1.0)][1] == sent[-1][1] > 0
            assert fleet.radio_up == [True, False]
            assert not fleet.sim.motors_on[1]
        finally:
            await fleet.close()
            sink.close()
    asyncio.run(body())


@pytest.mark.parametrize("argv", [["--kill", "3"], ["--kill", "1@-2"], ["--kill", "1@+"], ["--outage", "1@5"], ["--outage", "1@5:4"],
                                  ["--loss", "1.5"], ["--loss", "x%"], ["--latency", "-3"], ["--jitter", "nan"]])
def test_bad_impairment_and_fault_options_are_one_line_errors(argv, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(argv)
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_lockstep_refuses_delays_it_cannot_mean(capsys):
    from sitl_sim.cli import main

    assert main(["--count", "1", "--lockstep", "--latency", "50"]) == 2
    assert "need a paced fleet" in capsys.readouterr().err


def test_impairment_options():
    args = build_parser().parse_args(["--loss", "20%", "--latency", "100", "--jitter", "30", "--kill", "2@40",
                                      "--outage", "3@+10:14.5"])
    assert args.loss == pytest.approx(0.2) and args.latency == 100 and args.jitter == 30
    assert [(f.kind, f.system_id, f.start_s, f.end_s, f.after_arming) for f in args.kill + args.outage] == [
        ("kill", 2, 40.0, math.inf, False), ("outage", 3, 10.0, 14.5, True)]


def test_an_armed_vehicle_drains_its_battery_and_a_disarmed_one_does_not():
    """The fleet integrates every battery's current (idle plus hover current in proportion to thrust)
    on each tick; SYS_STATUS and BATTERY_STATUS report what was drawn."""
    async def body() -> tuple[list[float], list[tuple[int, int]]]:
        from gcs.flight.demo import free_udp_base
        fleet = SitlFleet(FleetConfig(initial_positions_m=np.array([[0.0, 0, 0], [30, 0, 0]]), origin=ORIGIN,
                                      autopilots=("px4",) * 2, base_port=free_udp_base(2)))
        await fleet.open()
        try:
            assert fleet.autopilots[0].arm(True, force=True) == M.MAV_RESULT_ACCEPTED
            assert fleet.autopilots[0].takeoff(float("nan"), fleet.endpoints[0].home.alt_m) == M.MAV_RESULT_ACCEPTED
            for _ in range(int(20.0 * fleet.config.loop_hz)):
                fleet.tick()
            status = [fleet.endpoints[i].telemetry.sys_status(fleet.now_s, fleet._telemetry.row(i)) for i in (0, 1)]
            return fleet.consumed_mah.tolist(), [(s.current_battery, s.battery_remaining) for s in status]
        finally:
            await fleet.close()

    consumed, status = asyncio.run(body())
    # 20 s at about the hover current, 15.5 A: some 86 mAh of 5000.
    assert 60.0 < consumed[0] < 110.0 and consumed[1] == 0.0
    (current_0, remaining_0), (current_1, remaining_1) = status
    assert current_0 > 1000 and remaining_0 == 98  # cA, %
    assert current_1 == 0 and remaining_1 == 100
