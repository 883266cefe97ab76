"""The start-up steps and what the ground station says while the fleet gets ready."""
from __future__ import annotations

from gcs.flight.startup import ReadinessStep, describe_progress, not_ready, pending_step
from gcs.flight.telemetry import StatusText
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint

ORIGIN = GeoPoint(53.567, 10.106, 10.0)
STEPS = (ReadinessStep("GPS 3D fix", lambda v: v.gps_fix_type >= M.GPS_FIX_TYPE_3D_FIX),
         ReadinessStep("EKF origin", lambda v: v.gps_origin is not None))


def _vehicle(system_id: int, *, fix: bool, origin: bool, armed: bool = False, said: str | None = None) -> Vehicle:
    vehicle = Vehicle(f"tcp:127.0.0.1:{5750 + 10 * system_id}", fleet_origin=ORIGIN)
    vehicle.system_id = system_id
    vehicle.gps_fix_type = M.GPS_FIX_TYPE_3D_FIX if fix else M.GPS_FIX_TYPE_NO_FIX
    vehicle.gps_origin = ORIGIN if origin else None
    vehicle.base_mode = M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    if said is not None:
        vehicle.statustexts.append(StatusText(M.MAV_SEVERITY_INFO, said))
        vehicle.statustext_count += 1
    return vehicle


def test_progress_names_the_first_step_not_every_vehicle_has():
    fleet = [(_vehicle(1, fix=True, origin=True), STEPS), (_vehicle(2, fix=True, origin=True), STEPS),
             (_vehicle(3, fix=True, origin=False), STEPS)]
    assert describe_progress(fleet) == ("waiting for EKF origin: 2 of 3 vehicles "
                                        "(GPS 3D fix 3/3, EKF origin 2/3, arming 0/3)")
    ready = [(_vehicle(i, fix=True, origin=True, armed=True), STEPS) for i in (1, 2)]
    assert describe_progress(ready) == "every vehicle ready (GPS 3D fix 2/2, EKF origin 2/2, arming 2/2)"


def test_past_the_limit_each_vehicle_not_ready_is_named_with_its_step_and_last_words():
    late = _vehicle(3, fix=True, origin=False, said="EKF3 IMU1 MAG0 initial yaw alignment complete")
    fleet = [(_vehicle(1, fix=True, origin=True, armed=True), STEPS), (late, STEPS),
             (_vehicle(2, fix=False, origin=False), STEPS), (_vehicle(4, fix=True, origin=True), STEPS)]
    assert pending_step(STEPS, late) is STEPS[1]
    assert not_ready(fleet, 60.0) == (
        "not ready to fly within the start-up limit of 60 s (--heartbeat-timeout): "
        "tcp:127.0.0.1:5780 (system 3): no EKF origin; vehicle says: 'EKF3 IMU1 MAG0 initial yaw alignment complete'; "
        "tcp:127.0.0.1:5770 (system 2): no GPS 3D fix")
