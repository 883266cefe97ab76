"""What a flight records about itself as data, for the callers that judge it (``gcs reproduce``).

Each event is also logged for a person; code that needs to know reads these, never the log text.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class SetpointGapWarning:
    """Two setpoints to one vehicle came further apart, in its own time, than half its setpoint
    timeout (PX4 COM_OF_LOSS_T, ArduCopter GUID_TIMEOUT), or than the timeout itself.

    Attributes:
        system_id: the vehicle's MAVLink system id.
        vehicle: its name, as the log messages give it.
        gap_s: vehicle time between the two setpoints.
        timeout_s: the autopilot's setpoint timeout.
        beyond_timeout: the gap passed the timeout itself (not only half of it).
    """

    system_id: int
    vehicle: str
    gap_s: float
    timeout_s: float
    beyond_timeout: bool
