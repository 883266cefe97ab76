"""Autopilot adapters: one class per autopilot family, chosen by the HEARTBEAT's MAV_AUTOPILOT.

Each adapter holds the sequence its family needs to get a vehicle from the ground to z_d
under external position control and back (:mod:`gcs.flight.adapters.px4`,
:mod:`gcs.flight.adapters.ardupilot`; what they share in :mod:`gcs.flight.adapters.base`),
and its family's facts (:mod:`protocol.px4`, :mod:`protocol.ardupilot`). The ground station
asks the adapter (:func:`adapter_for`) and never branches on the autopilot itself.
"""
from __future__ import annotations

from gcs.flight.adapters.ardupilot import ArduCopterAdapter
from gcs.flight.adapters.base import DEFAULT_SETTINGS, AutopilotAdapter, FlightSettings, UnsupportedAutopilot
from gcs.flight.adapters.px4 import Px4Adapter
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink

MULTIROTOR_TYPES = frozenset({
    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_TYPE_OCTOROTOR, mavlink.MAV_TYPE_TRICOPTER,
    mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_TYPE_HELICOPTER, mavlink.MAV_TYPE_DECAROTOR,
    mavlink.MAV_TYPE_DODECAROTOR,
})


ADAPTERS: dict[int, type[AutopilotAdapter]] = {cls.autopilot: cls for cls in (Px4Adapter, ArduCopterAdapter)}
"""Adapter class by MAV_AUTOPILOT value."""


def adapter_for(vehicle: Vehicle, settings: FlightSettings = DEFAULT_SETTINGS) -> AutopilotAdapter:
    """The adapter for a bound vehicle's autopilot.

    Raises:
        UnsupportedAutopilot: no adapter for its MAV_AUTOPILOT, or it is not a multirotor.
    """
    cls = ADAPTERS.get(vehicle.autopilot)
    if cls is None:
        supported = ", ".join(f"{c.family} ({_enum_name('MAV_AUTOPILOT', a)})" for a, c in ADAPTERS.items())
        raise UnsupportedAutopilot(f"{vehicle.name}: autopilot {_enum_name('MAV_AUTOPILOT', vehicle.autopilot)} "
                                   f"is not supported; supported: {supported}")
    if vehicle.mav_type not in MULTIROTOR_TYPES:
        raise UnsupportedAutopilot(f"{vehicle.name}: vehicle type {_enum_name('MAV_TYPE', vehicle.mav_type)} "
                                   f"cannot fly the formation; it needs multirotors")
    return cls(vehicle, settings)


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum}({value})"
