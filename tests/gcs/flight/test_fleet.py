"""gcs.flight.fleet without sockets: the GCS heartbeat's pace, and the formation tick's wait."""
from __future__ import annotations

import asyncio
import time

from gcs.flight.fleet import Fleet
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint


class _Link:
    def __init__(self) -> None:
        self.sent = []

    def send(self, msg) -> None:
        self.sent.append(msg)


def _vehicle() -> Vehicle:
    vehicle = Vehicle("udpout:127.0.0.1:14540", fleet_origin=GeoPoint(53.567, 10.106, 10.0))
    vehicle.link = _Link()
    vehicle.system_id, vehicle.component_id = 7, 1
    return vehicle


def _position_report(time_boot_ms: int) -> M.MAVLink_message:
    msg = M.MAVLink_local_position_ned_message(time_boot_ms, 0.0, 0.0, -10.0, 0.0, 0.0, 0.0)
    msg._header = M.MAVLink_header(msg.id, srcSystem=7, srcComponent=1)
    return msg


def test_the_gcs_heartbeat_is_one_hertz_of_each_vehicles_own_clock():
    async def body() -> tuple[int, int]:
        fast, silent = _vehicle(), _vehicle()
        fleet = Fleet([fast, silent])
        sending = asyncio.get_running_loop().create_task(fleet._send_heartbeats())
        start = time.monotonic()
        while (wall := time.monotonic() - start) < 0.5:
            fast.receive(_position_report(int(20_000 * wall)))  # a fleet at 20x: its telemetry's time_boot_ms
            await asyncio.sleep(0.005)
        sending.cancel()
        return len(fast.link.sent), len(silent.link.sent)

    fast_beats, silent_beats = asyncio.run(body())
    assert 7 <= fast_beats <= 11  # 10 s of its time
    assert silent_beats == 1  # no clock yet: 1 Hz of wall time


def test_a_cancel_in_the_pass_that_completes_the_wait_still_cancels_it():
    """SIGINT cancels the formation while it waits for a tick's report; if that report arrives in the
    same loop pass, the wait must still end in CancelledError (Python 3.11's wait_for would return)."""
    async def body() -> str:
        vehicle = _vehicle()
        fleet = Fleet([vehicle])
        reported = False
        waiting = asyncio.get_running_loop().create_task(fleet.when(lambda v: reported, what="a report"))
        await asyncio.sleep(0.01)
        reported = True
        assert vehicle.on_update is not None
        vehicle.on_update(vehicle)  # the report ...
        waiting.cancel()  # ... and the interrupt, one pass
        try:
            await waiting
        except asyncio.CancelledError:
            return "cancelled"
        return "returned"

    assert asyncio.run(body()) == "cancelled"
