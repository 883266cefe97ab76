"""FormationFlight's record of itself: the setpoint-gap warnings of a flight, as data in its RunResult.

An in-process PX4 fleet (COM_OF_LOSS_T 1 s) flies a short formation while the ground station
skips 12 ticks (0.6 s) of setpoints: every vehicle sees one 0.65 s gap, past half its timeout.
"""
from __future__ import annotations

import asyncio
import logging

import numpy as np

from gcs.flight.demo import free_udp_base
from gcs.flight.fleet import Fleet
from gcs.flight.run import FormationFlight, RunConfig, RunResult
from gcs.scenarios.scenario import load_scenario
from protocol.frames import GeoPoint
from sitl_sim.fleet import FleetConfig, SitlFleet

SCENARIO = "paper-three-continuous"
SKIPPED_TICKS = range(20, 32)


def test_a_flight_that_falls_behind_reports_its_setpoint_gaps_in_its_result(caplog, monkeypatch):
    scenario = load_scenario(SCENARIO)
    send_setpoints = Fleet.send_setpoints
    ticks = [0]

    def falling_behind(fleet: Fleet, pos_m: np.ndarray, vel_mps: np.ndarray, acc_mps2: np.ndarray) -> None:
        ticks[0] += 1
        if ticks[0] not in SKIPPED_TICKS:
            send_setpoints(fleet, pos_m, vel_mps, acc_mps2)

    monkeypatch.setattr(Fleet, "send_setpoints", falling_behind)

    async def body() -> RunResult:
        positions = scenario.initial_positions_m.copy()
        positions[:, 2] = 0.0
        origin = scenario.origin
        config = FleetConfig(initial_positions_m=positions,
                             origin=GeoPoint(origin.lat_deg, origin.lon_deg, origin.alt_m),
                             autopilots=("px4",) * 3, base_port=free_udp_base(3), speedup=5.0)
        sim = SitlFleet(config)
        await sim.open()
        stop = asyncio.Event()
        running = asyncio.get_running_loop().create_task(sim.run(stop))
        try:
            urls = tuple(f"udpout:127.0.0.1:{config.base_port + i}" for i in range(3))
            return await FormationFlight(scenario, RunConfig(urls=urls, duration_s=3.0, heartbeat_timeout_s=5.0)).fly()
        finally:
            stop.set()
            await running
            await sim.close()

    with caplog.at_level(logging.WARNING, logger="gcs.flight.setpoints"):
        result = asyncio.run(body())
    warnings = result.setpoint_gap_warnings
    logged = [r.getMessage() for r in caplog.records if "not keeping up" in r.getMessage()]
    assert len(warnings) == len(logged)
    assert all(w.vehicle in text for w, text in zip(warnings, logged))
    skipped = [w for w in warnings if 0.6 <= w.gap_s < 1.0]
    assert sorted(w.system_id for w in skipped) == [1, 2, 3]
    assert all(not w.beyond_timeout and w.timeout_s == 1.0 for w in skipped)
