"""gcs.flight.vehicles without sockets: the setpoint-rate report a falling-behind ground station gives, and the
GCS heartbeat's pace."""
from __future__ import annotations

import asyncio
import logging
import time

import numpy as np

from gcs.flight.vehicles import Fleet, Vehicle
from protocol.frames import GeoPoint


class _Link:
    def __init__(self) -> None:
        self.sent = []

    def send(self, msg) -> None:
        self.sent.append(msg)


def _vehicle(timeout_s: float | None) -> Vehicle:
    vehicle = Vehicle("udpout:127.0.0.1:14540", fleet_origin=GeoPoint(53.567, 10.106, 10.0))
    vehicle.link = _Link()
    vehicle.system_id, vehicle.component_id = 7, 1
    vehicle.setpoint_timeout_s = timeout_s
    return vehicle


def _send_at(vehicle: Vehicle, times_s: list[float]) -> None:
    for t in times_s:
        vehicle.time_s = t
        vehicle.send_local_setpoint(np.zeros((3, 3)))


def test_a_steady_stream_reports_nothing_and_tracks_the_longest_gap(caplog):
    vehicle = _vehicle(1.0)
    with caplog.at_level(logging.WARNING, logger="gcs.flight.vehicles"):
        _send_at(vehicle, [k * 0.05 for k in range(100)])
    assert not caplog.records
    assert abs(vehicle.longest_setpoint_gap_s - 0.05) < 1e-9
    assert vehicle.setpoints_sent == 100


def test_gaps_near_then_past_the_timeout_are_reported_once_each(caplog):
    vehicle = _vehicle(1.0)
    with caplog.at_level(logging.WARNING, logger="gcs.flight.vehicles"):
        _send_at(vehicle, [0.0, 0.05, 0.7, 0.75, 1.4, 1.45, 2.7, 2.75, 5.0])
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2
    assert "system 7" in messages[0] and "0.65 s" in messages[0] and "close to its 1 s" in messages[0]
    assert "1.25 s" in messages[1] and "beyond its 1 s" in messages[1]


def test_without_a_known_timeout_only_the_gap_is_kept(caplog):
    vehicle = _vehicle(None)
    with caplog.at_level(logging.WARNING, logger="gcs.flight.vehicles"):
        _send_at(vehicle, [0.0, 3.0])
    assert not caplog.records and vehicle.longest_setpoint_gap_s == 3.0


def test_the_gcs_heartbeat_is_one_hertz_of_each_vehicles_own_clock():
    async def body() -> tuple[int, int]:
        fast, silent = _vehicle(None), _vehicle(None)
        fleet = Fleet([fast, silent])
        sending = asyncio.get_running_loop().create_task(fleet._send_heartbeats())
        start = time.monotonic()
        while (wall := time.monotonic() - start) < 0.5:
            fast._last_rx_wall_s = time.monotonic()
            fast._clock(int(20_000 * wall))  # a fleet at 20x: its telemetry's time_boot_ms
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
        vehicle = _vehicle(None)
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
