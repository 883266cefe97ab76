"""When ``gcs run``'s formation tick goes: with every vehicle's report of its time, not only the
leader's, and without stalling on a vehicle whose report does not come."""
from __future__ import annotations

import asyncio

import numpy as np

from gcs.flight.health import FleetHealth
from gcs.flight.run import REPORT_GRACE_S, TICK_TOLERANCE_S, FormationFlight
from gcs.flight.fleet import Fleet
from gcs.flight.telemetry import LocalPosition
from gcs.flight.vehicle import Vehicle
from protocol.frames import GeoPoint

PERIOD_S = 0.05


def _fleet(n: int) -> tuple[list[Vehicle], Fleet, FleetHealth]:
    vehicles = []
    for i in range(n):
        vehicle = Vehicle(f"udpout:127.0.0.1:{14540 + i}", fleet_origin=GeoPoint(53.567, 10.106, 10.0))
        vehicle.system_id, vehicle.component_id = i + 1, 1
        vehicles.append(vehicle)
        _report(vehicle, 0.0, notify=False)
    health = FleetHealth(vehicles, leader=0)
    health.start()
    return vehicles, Fleet(vehicles), health


def _report(vehicle: Vehicle, t_s: float, *, notify: bool = True) -> None:
    vehicle.clock.time_s = t_s
    vehicle.local_position = LocalPosition(time_s=t_s, pos_ned_m=np.zeros(3), vel_ned_mps=np.zeros(3))
    if notify and vehicle.on_update is not None:
        vehicle.on_update(vehicle)


async def _settle() -> None:
    """Let the event loop run what is ready (a wait that ends takes a few passes to return)."""
    for _ in range(5):
        await asyncio.sleep(0)


def _tick(fleet: Fleet, health: FleetHealth, k: int) -> asyncio.Task[None]:
    due = k * PERIOD_S - TICK_TOLERANCE_S
    return asyncio.get_running_loop().create_task(FormationFlight._tick_due(fleet, health, due, due - PERIOD_S))


def test_the_tick_waits_for_the_report_of_its_time_from_every_vehicle():
    async def body() -> list[bool]:
        vehicles, fleet, health = _fleet(3)
        tick = _tick(fleet, health, 1)
        done = []
        for vehicle in vehicles:  # the leader first, as our fleet sends them
            await _settle()
            done.append(tick.done())
            _report(vehicle, PERIOD_S)
        await _settle()
        done.append(tick.done())
        return done

    assert asyncio.run(body()) == [False, False, False, True]


def test_a_missing_report_costs_the_grace_once_then_is_not_waited_for():
    async def body() -> tuple[float, bool, bool]:
        vehicles, fleet, health = _fleet(3)
        loop = asyncio.get_running_loop()
        tick = _tick(fleet, health, 1)
        await _settle()
        _report(vehicles[0], PERIOD_S)
        _report(vehicles[1], PERIOD_S)  # vehicles[2]'s report of this time is lost
        first = loop.time()
        await tick
        waited_s = loop.time() - first
        tick = _tick(fleet, health, 2)  # vehicles[2] missed the last tick: not waited for now
        await _settle()
        _report(vehicles[0], 2 * PERIOD_S)
        _report(vehicles[1], 2 * PERIOD_S)
        await _settle()
        without_it = tick.done()
        await tick
        _report(vehicles[2], 2 * PERIOD_S)  # heard again, on time: waited for from the next tick
        tick = _tick(fleet, health, 3)
        _report(vehicles[0], 3 * PERIOD_S)
        _report(vehicles[1], 3 * PERIOD_S)
        await _settle()
        waits_again = not tick.done()
        _report(vehicles[2], 3 * PERIOD_S)
        await tick
        return waited_s, without_it, waits_again

    waited_s, without_it, waits_again = asyncio.run(body())
    assert REPORT_GRACE_S * 0.9 <= waited_s < REPORT_GRACE_S + 0.05
    assert without_it and waits_again


def test_a_released_vehicle_is_not_waited_for():
    async def body() -> bool:
        vehicles, fleet, health = _fleet(2)
        vehicles[1].released = "landed by its pilot"
        tick = _tick(fleet, health, 1)
        await _settle()
        _report(vehicles[0], PERIOD_S)
        await _settle()
        return tick.done()

    assert asyncio.run(body())
