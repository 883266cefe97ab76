"""Start-up as the firmware behaves: what each vehicle must reach before it can fly, and how far the fleet is.

A real autopilot is not ready when its first HEARTBEAT comes. ArduCopter SITL has a 3D GPS fix
some 10 s after boot, its EKF origin (GPS_GLOBAL_ORIGIN) at about 20 s, sends no
LOCAL_POSITION_NED before that, and refuses to arm ("PreArm: Need Position Estimate") until
about 43 s; PX4 SIH needs 4-5 s for its estimator. Each adapter names its family's steps
(:class:`ReadinessStep`, checked on the vehicle's telemetry, in order); the ground station
waits for all of them, and for arming to be accepted, bounded by one start-up limit
(``--heartbeat-timeout``, counted from the start of the run), says every few seconds how far
the fleet is ("EKF origin: 2 of 3 vehicles"), and past the limit fails naming each vehicle
not ready, the step it waits for and the last thing it said. No I/O here.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from gcs.flight.vehicle import Condition, Vehicle

STARTUP_REPORT_INTERVAL_S = 5.0  # wall time between two progress lines while the fleet starts up
ARMED_STEP = "arming"


@dataclass(frozen=True)
class ReadinessStep:
    """One thing a vehicle must have before it can fly: ``name`` as the user reads it ("EKF origin"),
    ``done(vehicle)`` whether it has it."""

    name: str
    done: Condition


def telemetry_arrived(vehicle: Vehicle) -> bool:
    """The streams asked for are coming (ATTITUDE comes first, before any position)."""
    return vehicle.tilt_rad is not None


def position_estimate(vehicle: Vehicle) -> bool:
    """LOCAL_POSITION_NED arrives and the vehicle's local origin is placed in the fleet frame."""
    return vehicle.pos_m is not None


def pending_step(steps: Sequence[ReadinessStep], vehicle: Vehicle) -> ReadinessStep | None:
    """The first of ``steps`` ``vehicle`` has not reached (None: ready)."""
    return next((step for step in steps if not step.done(vehicle)), None)


def progress(fleet_steps: Sequence[tuple[Vehicle, Sequence[ReadinessStep]]]) -> list[tuple[str, int, int]]:
    """For each step name, in the order the steps come, how many vehicles have it and how many need it;
    the last entry is "arming" (armed)."""
    counts: dict[str, list[int]] = {}
    for vehicle, steps in fleet_steps:
        for step in steps:
            entry = counts.setdefault(step.name, [0, 0])
            entry[0] += step.done(vehicle)
            entry[1] += 1
    armed = sum(vehicle.armed for vehicle, _ in fleet_steps)
    return [(name, done, total) for name, (done, total) in counts.items()] + [(ARMED_STEP, armed, len(fleet_steps))]


def describe_progress(fleet_steps: Sequence[tuple[Vehicle, Sequence[ReadinessStep]]]) -> str:
    """``"waiting for EKF origin: 2 of 3 vehicles (GPS 3D fix 3/3, ...)"``: the first step not every
    vehicle has, then every count."""
    counts = progress(fleet_steps)
    first = next(((name, done, total) for name, done, total in counts if done < total), None)
    every = ", ".join(f"{name} {done}/{total}" for name, done, total in counts)
    if first is None:
        return f"every vehicle ready ({every})"
    name, done, total = first
    return f"waiting for {name}: {done} of {total} vehicles ({every})"


def not_ready(fleet_steps: Sequence[tuple[Vehicle, Sequence[ReadinessStep]]], bound_s: float) -> str:
    """The error past the start-up limit, while vehicles are not ready: each of them, the step it
    waits for and its last words (a refused arming, later, says its own)."""
    lines = []
    for vehicle, steps in fleet_steps:
        step = pending_step(steps, vehicle)
        if step is not None:
            lines.append(f"{vehicle.name}: no {step.name}{vehicle.status_hint()}")
    return (f"not ready to fly within the start-up limit of {bound_s:g} s (--heartbeat-timeout): "
            + "; ".join(lines))
