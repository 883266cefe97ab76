"""One formation of PX4 and ArduPilot vehicles, over UDP and TCP; and a pilot taking two of them away.

The loopback flight: ``sitl-fleet`` serves a mixed fleet, each vehicle on UDP and on TCP
(``--tcp-base-port``, ArduPilot SITL's 5760 style), placed by the scenario's layout around
another origin, so the vehicles are not where the scenario put them: ``gcs run --connect``
reaches the ArduPilot vehicles over TCP and UDP and flies them from where they are, with
``--leader`` naming the leader by system id.

The takeover: mid-flight a second ground station switches one ArduPilot vehicle to LOITER
and one PX4 vehicle to POSCTL (as a pilot's RC mode switch would); the ground station
reports both and sends them nothing more, while the leader flies on and lands.
"""
from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from gcs.flight.run import FormationFlight, RunConfig
from gcs.scenarios.scenario import load_scenario
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic
from protocol.link import open_link
from protocol.modes import copter_do_set_mode_params, copter_mode_number, px4_custom_mode, px4_do_set_mode_params
from sitl_sim.autopilot import Behaviour
from sitl_sim.fleet import FleetConfig, SitlFleet
from tests.fleet_process import GCS_RUN_TIMEOUT_S, GcsClient
from tests.interop.conftest import free_tcp_base

SWARM = "paper-three-continuous"
SPEEDUP = "10"  # at 20 a loaded machine can starve the GCS past the 1 s offboard-loss failsafe
FLIGHT_S = 90.0
SHIFT_ENU_M = np.array([33.0, -27.0, 0.0])  # where the fleet really is, from the scenario's origin
TAKEOVER_AT_S = 5.0  # formation time
TAKEOVER_FLIGHT_S = 25.0


def _scenario_origin() -> GeoPoint:
    origin = load_scenario(SWARM).origin
    return GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m)


def _shifted_home() -> str:
    lat, lon, alt = enu_to_geodetic(SHIFT_ENU_M, _scenario_origin())
    return f"{float(lat):.9f},{float(lon):.9f},{float(alt):.3f}"


@pytest.mark.slow
def test_px4_and_ardupilot_fly_one_formation_over_udp_and_tcp(sitl, gcs):
    tcp = free_tcp_base(3)
    fleet = sitl("--scenario", SWARM, "--home", _shifted_home(), "--autopilot", "px4,ardupilot,ardupilot",
                 "--tcp-base-port", str(tcp), "--speedup", SPEEDUP, count=3)
    urls = [f"udpout:127.0.0.1:{fleet.base_port}", f"tcp:127.0.0.1:{tcp + 1}",
            f"udpout:127.0.0.1:{fleet.base_port + 2}"]
    flight = gcs("run", SWARM, "--connect", *urls, "--leader", "2", "--duration", f"{FLIGHT_S:g}",
                 "--no-dashboard", timeout_s=GCS_RUN_TIMEOUT_S)
    assert flight.returncode == 0, flight.stderr
    m = flight.metrics
    scenario = load_scenario(SWARM)
    assert m["autopilots"] == ["PX4", "ArduPilot", "ArduPilot"]
    assert m["links"] == urls
    assert m["sim_time_s"] == pytest.approx(FLIGHT_S)
    assert m["released"] == {}
    assert m["min_pair_distance_m"] >= scenario.safety_distance_m
    assert m["max_altitude_error_m"] < 0.5
    # They flew from where they were, not from where the scenario put them.
    start = np.array(m["trajectory"][0]["pos_m"])
    expected = scenario.initial_positions_m + SHIFT_ENU_M
    np.testing.assert_allclose(start[:, :2], expected[:, :2], atol=1.0)
    # Vehicle 1 (system 2) led: the leader-target distance is its own.
    last = m["trajectory"][-1]
    own = np.linalg.norm(np.array(last["pos_m"][1]) - np.array(last["target_m"]))
    assert m["leader_target_distance_final_m"] == pytest.approx(own, abs=0.01)


async def _take_over(sim: SitlFleet, z_d_m: float) -> float:
    """Once every vehicle holds z_d under external control, plus TAKEOVER_AT_S of sim time (the
    formation flies by then), a second GCS switches vehicle 1 to LOITER and vehicle 2 to POSCTL.

    Returns the sim time at which both switches were seen in HEARTBEAT.
    """
    def all_up() -> bool:
        return all(ap.armed and ap.behaviour is Behaviour.EXTERNAL and abs(s.pos_m[2] - z_d_m) < 0.3
                   for ap, s in zip(sim.autopilots, (sim.endpoints[i].read_state() for i in range(3))))

    while not all_up():
        await asyncio.sleep(0.02)
    up_s = sim.now_s
    while sim.now_s < up_s + TAKEOVER_AT_S:
        await asyncio.sleep(0.02)
    base = sim.config.base_port
    loiter, posctl = copter_mode_number("LOITER"), px4_custom_mode("POSCTL")
    for index, params, mode in ((1, copter_do_set_mode_params("LOITER"), loiter),
                                (2, px4_do_set_mode_params("POSCTL"), posctl)):
        pilot = await GcsClient.connect(base + index, sysid=index + 1)
        try:
            assert (await pilot.command(M.MAV_CMD_DO_SET_MODE, *params)).result == M.MAV_RESULT_ACCEPTED
            await pilot.wait("HEARTBEAT", lambda m, mode=mode: m.custom_mode == mode)
        finally:
            await pilot.close()
    return sim.now_s


def test_a_vehicle_taken_over_mid_flight_is_reported_and_left_alone(caplog, monkeypatch):
    scenario = load_scenario(SWARM)
    setpoint_times: list[list[float]] = [[], [], []]
    released_vehicles: list[Vehicle] = []
    sent_at_release: list[tuple[int | None, int]] = []
    release = Vehicle.release

    def recording_release(vehicle: Vehicle, reason: str) -> None:
        released_vehicles.append(vehicle)
        sent_at_release.append((vehicle.system_id, vehicle.setpoints.sent))
        release(vehicle, reason)

    monkeypatch.setattr(Vehicle, "release", recording_release)

    async def body() -> tuple[dict[str, Any], float, SitlFleet]:
        positions = scenario.initial_positions_m.copy()
        positions[:, 2] = 0.0
        # Setpoints counted at each endpoint's on_message: message by message (the batch path reads them
        # raw off the link, past it).
        config = FleetConfig(initial_positions_m=positions, origin=_scenario_origin(),
                             autopilots=("px4", "ardupilot", "px4"), base_port=free_udp_base(3),
                             speedup=float(SPEEDUP), codec="pymavlink")
        sim = SitlFleet(config)
        await sim.open()
        for i, endpoint in enumerate(sim.endpoints):
            def counting(msg, handle=endpoint.on_message, i=i) -> None:
                if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                    setpoint_times[i].append(sim.now_s)
                handle(msg)
            endpoint.on_message = counting
        stop = asyncio.Event()
        running = asyncio.get_running_loop().create_task(sim.run(stop))
        try:
            urls = tuple(f"udpout:127.0.0.1:{config.base_port + i}" for i in range(3))
            flight = FormationFlight(scenario, RunConfig(urls=urls, duration_s=TAKEOVER_FLIGHT_S,
                                                         heartbeat_timeout_s=5.0))
            takeover = asyncio.get_running_loop().create_task(_take_over(sim, scenario.z_d_m))
            result = await flight.fly()
            return result.metrics, await takeover, sim
        finally:
            stop.set()
            await running
            await sim.close()

    with caplog.at_level("WARNING", logger="gcs.flight.vehicle"):
        metrics, switched_s, sim = asyncio.run(body())
    reports = [r.getMessage() for r in caplog.records if "no more setpoints to it" in r.getMessage()]
    assert len(reports) == 2 and "(system 2): left GUIDED (now LOITER)" in reports[0]
    released = metrics["released"]
    assert [reason for reason in released.values()] == ["left GUIDED (now LOITER)", "left OFFBOARD (now POSCTL)"]
    # Not one setpoint left the ground station for the two after it saw the switch (it reads its links a
    # little behind the simulation that shares its event loop, so the vehicles' clock cannot tell); the
    # leader got them to the end and landed, the two others still fly their pilot's mode.
    assert [(v.system_id, v.setpoints.sent) for v in released_vehicles] == sent_at_release
    end_s = setpoint_times[0][-1]
    # The leader kept receiving setpoints to the end of the flight (the switch is seen up to a
    # few sim seconds late on a loaded machine, hence the margin).
    assert end_s > switched_s + TAKEOVER_FLIGHT_S - TAKEOVER_AT_S - 3.0
    for i in (1, 2):
        assert setpoint_times[i][-1] < end_s - TAKEOVER_FLIGHT_S / 2
    assert not sim.autopilots[0].armed
    assert (sim.autopilots[1].mode, sim.autopilots[2].mode) == ("LOITER", "POSCTL")
    assert sim.autopilots[1].armed and sim.autopilots[2].armed


def test_a_vehicle_on_udp_and_tcp_sends_the_same_frames_on_both():
    async def body() -> tuple[list[tuple[str, int]], list[tuple[str, int]], int]:
        base, tcp = free_udp_base(1), free_tcp_base(1)
        config = FleetConfig(initial_positions_m=np.zeros((1, 3)), origin=_scenario_origin(), autopilots=("ardupilot",),
                             base_port=base, tcp_base_port=tcp, speedup=float(SPEEDUP))
        sim = SitlFleet(config)
        await sim.open()
        stop = asyncio.Event()
        running = asyncio.get_running_loop().create_task(sim.run(stop))
        heard: dict[str, list[tuple[str, int]]] = {"udp": [], "tcp": []}
        links = {}
        try:
            for kind, url in (("udp", f"udpout:127.0.0.1:{base}"), ("tcp", f"tcp:127.0.0.1:{tcp}")):
                links[kind] = await open_link(url, source_system=255, source_component=190,
                                              on_message=lambda m, kind=kind: heard[kind].append(
                                                  (m.get_type(), m.get_seq())))
            beat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
            links["udp"].send(beat)
            links["tcp"].send(beat)
            # A command on TCP changes the one vehicle both links see.
            ack = links["tcp"].wait_for(lambda m: m.get_type() == "COMMAND_ACK", 2.0)
            links["tcp"].send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                                             *copter_do_set_mode_params("GUIDED"), 0, 0, 0, 0, 0))
            await ack
            guided = copter_mode_number("GUIDED")
            await links["udp"].wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == guided, 5.0)
            await links["tcp"].wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == guided, 5.0)
            return heard["udp"], heard["tcp"], guided
        finally:
            for link in links.values():
                await link.aclose()
            stop.set()
            await running
            await sim.close()

    udp, tcp, _ = asyncio.run(body())
    # Both links carry one stream of frames: same messages, same sequence numbers, from when both listen.
    first = next(frame for frame in tcp if frame in udp)
    udp_tail, tcp_tail = udp[udp.index(first):], tcp[tcp.index(first):]
    common = min(len(udp_tail), len(tcp_tail))
    assert common >= 3 and udp_tail[:common] == tcp_tail[:common]
