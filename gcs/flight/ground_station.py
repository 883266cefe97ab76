"""The ground station as its vehicles see it: its component id and its HEARTBEAT (its system id,
shared with the SITL's SYSID_MYGCS default, is :data:`protocol.defaults.GCS_SYSTEM_ID`).

The HEARTBEAT goes to every vehicle once per second of that vehicle's own clock
(``time_boot_ms``): an autopilot times its GCS failsafe (ArduCopter FS_GCS_TIMEOUT) on that
clock, so a fleet simulated 20x faster must still hear one every vehicle second, not every 20.
"""
from __future__ import annotations

from protocol.dialect import mavlink
from protocol.link import Message

GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
GCS_HEARTBEAT_INTERVAL_S = 1.0  # of each vehicle's own time (wall time while its clock is unknown or stopped)


def gcs_heartbeat() -> Message:
    """The ground station's HEARTBEAT: MAV_TYPE_GCS, no autopilot, active."""
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                             mavlink.MAV_STATE_ACTIVE, 3)
