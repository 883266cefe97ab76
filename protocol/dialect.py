"""The one MAVLink dialect both sides speak, chosen here once, at import.

``ardupilotmega`` is the common dialect plus ArduPilot's messages, so it decodes traffic
from PX4 and ArduPilot alike. Its parser is MAVLink 2 and accepts MAVLink 1 frames too.
No environment variable (``MAVLINK20``, ``MAVLINK_DIALECT``) is read or set anywhere.
"""
from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["mavlink"]
