"""The ground station's defaults and choices, each defined here once.

Plain values (no numpy, numba or pymavlink), so that ``gcs --help`` shows them without
loading the formation law or the MAVLink flight; the library modules import them from here.
The defaults both programs share (ports, system ids) are in :mod:`protocol.defaults`, the
simulated fleet's in :mod:`sitl_sim.defaults`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Literal

# The formation's tick and setpoint rate, Hz of vehicle time (offline: of sim time).
DEFAULT_RATE_HZ = 20.0

# The MAVLink flight (gcs.flight): the start-up limit, wall time from the start of the run by which
# every autopilot must be heard, ready and armed (ArduCopter SITL arms some 43 s after boot, so a
# ground station started with it needs more than that); a vehicle unheard this long (vehicle
# time) is lost (gcs.flight.health).
DEFAULT_HEARTBEAT_TIMEOUT_S = 60.0
DEFAULT_LOST_AFTER_S = 3.0
# Resends of a command without an ACK. Under 20 % loss each way a command and its ACK both get
# through with p = 0.64, so 9 attempts all fail with p = 1e-4 (4 would with p = 0.02); a vehicle
# that never answers costs 9 s of its time instead of 4.
DEFAULT_COMMAND_RETRIES = 8
# The ground station is behind when this share of its ticks answered a period late: in one
# window of ticks for the flight's warnings (gcs.flight.lag), of the whole formation for its
# verdict (gcs.record.verdict).
LATE_FRACTION = 0.1
PX4_TAKEOFF_METHODS = ("offboard", "auto")
DEFAULT_PX4_TAKEOFF = "offboard"
# gcs demo flies the whole formation in about this much wall time.
DEMO_WALL_TIME_S = 60.0
# gcs replay's display plays the flight this many times faster than recorded.
DEFAULT_REPLAY_SPEED = 1.0

# The offline run's vehicle models (gcs.offline.simulate).
Model = Literal["point-mass", "quadrotor"]
MODELS: tuple[str, ...] = ("point-mass", "quadrotor")
DEFAULT_MODEL: Model = "quadrotor"

# What a formation setpoint carries (gcs run, gcs simulate): "full" is position, velocity and
# acceleration feed-forward (the extension of sitl_sim.control); "position" is the paper's own
# form, position only, so the vehicle's loops (37)-(38) regulate to it without feed-forward.
SetpointForm = Literal["full", "position"]
SETPOINT_FORMS: tuple[str, ...] = ("full", "position")
DEFAULT_SETPOINT_FORM: SetpointForm = "full"

# How ``gcs run`` frames the fleet's high-rate messages: "batch" decodes a pass's LOCAL_POSITION_NED and
# ATTITUDE and packs a tick's SET_POSITION_TARGET_LOCAL_NED for the whole fleet at once
# (protocol.batch_codec, the bytes pymavlink gives); "pymavlink" one message at a time, as before.
# Signed links always take the pymavlink path.
Codec = Literal["batch", "pymavlink"]
CODECS: tuple[str, ...] = ("batch", "pymavlink")
DEFAULT_CODEC: Codec = "batch"

# The paper's reproduction (gcs.paper.reproduce): the report and its figures.
DOC_NAME = "paper-reproduction.md"
FIGURES_DIR = "figures"
DEFAULT_OUT_DIR = Path("docs")
# Vehicles × (sim s / wall s) the loopback sustains on a loaded two-core machine; a flight that
# shows the ground station falling behind is flown again at half the speed-up.
MAVLINK_SPEEDUP_BUDGET = 40.0
MAX_MAVLINK_SPEEDUP = 20.0

# Generated grid scenarios (gcs.scenarios.grid).
DEFAULT_GRID_SPACING_M = 28.0
DEFAULT_GRID_DURATION_S = 60.0
DEFAULT_GRID_TARGET_SPEED_MPS = 0.5
