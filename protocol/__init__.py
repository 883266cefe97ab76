"""The MAVLink layer shared by the SITL fleet and the ground station.

The dialect is chosen once, in :mod:`protocol.dialect`, when this package is imported.
"""
from protocol.dialect import mavlink

__all__ = ["mavlink"]
