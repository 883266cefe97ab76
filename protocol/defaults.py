"""Defaults the fleet and the ground station share, and those of :mod:`protocol` the command lines show.

Plain numbers (no numpy, asyncio or pymavlink), so that ``sitl-fleet --help`` and ``gcs --help``
show them without loading the MAVLink layer.
"""

# Where sitl-fleet serves vehicle i (UDP DEFAULT_BASE_PORT + i, system id DEFAULT_SYSID_BASE + i)
# and where gcs run looks for it.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_BASE_PORT = 14540
DEFAULT_SYSID_BASE = 1
# The ground station's own system id.
GCS_SYSTEM_ID = 255
# --busy-poll: wall seconds to poll before sleeping, per wait (protocol.busy_poll).
DEFAULT_SPIN_S = 0.005
# A reordered packet is held back by this much beyond its normal delay (sim seconds), enough
# for the packets behind it at telemetry rates (≥ 20 Hz) to overtake it (protocol.impairment).
DEFAULT_REORDER_HOLD_S = 0.06
