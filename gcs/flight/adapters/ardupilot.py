"""The ArduCopter adapter, after ArduPilot's "Requesting Data From The Autopilot", "Copter
Commands in Guided Mode" and "Pre-Arm Safety Checks".

ArduCopter sends only HEARTBEAT until streams are requested, so ask for each message with
MAV_CMD_SET_MESSAGE_INTERVAL (ArduPilot 4.0+, from AUTOPILOT_VERSION), falling back to
REQUEST_DATA_STREAM groups if that is refused; wait for the EKF origin (GPS_GLOBAL_ORIGIN,
re-requested), a 3D fix (GPS_RAW_INT.fix_type ≥ 3) and LOCAL_POSITION_NED, which ArduCopter sends
only once it has the origin (some 20 s after boot), showing the "PreArm:" STATUSTEXTs meanwhile;
then GUIDED (mode 4), arm (retried while it says "PreArm: Need Position Estimate", about 20 s
more), MAV_CMD_NAV_TAKEOFF with param7 the altitude above
home (home is where it armed), wait for z_d, and only then stream position targets (GUIDED
takes them once airborne). LOCAL_POSITION_NED and SET_POSITION_TARGET_LOCAL_NED are relative
to the EKF origin, not home, so an ArduPilot vehicle is placed only from GPS_GLOBAL_ORIGIN.
"""
from __future__ import annotations

import logging

import numpy as np

from gcs.flight.adapters.base import (STREAM_START_TIMEOUT_S, TAKEOFF_MARGIN_S, VERTICAL_SPEED_FLOOR_MPS,
                                      AutopilotAdapter, forget_wait, hold_source)
from gcs.flight.startup import ReadinessStep, position_estimate, telemetry_arrived
from protocol.ardupilot import ARDUCOPTER, MESSAGE_INTERVAL_SINCE
from protocol.dialect import mavlink

logger = logging.getLogger(__name__)

ATTITUDE_INTERVAL_S = 0.1
GLOBAL_POSITION_INTERVAL_S = 0.2
STATUS_INTERVAL_S = 1.0


class ArduCopterAdapter(AutopilotAdapter):
    """ArduCopter: streams on request, EKF origin and 3D fix, GUIDED, arm, NAV_TAKEOFF, then targets."""

    facts = ARDUCOPTER

    def land_params(self) -> tuple[float, ...]:
        return (0.0,) * 7  # latitude and longitude 0: land at the current location

    def _intervals_s(self) -> dict[int, float]:
        return {
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.settings.position_interval_s,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: ATTITUDE_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: GLOBAL_POSITION_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: STATUS_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: STATUS_INTERVAL_S,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: STATUS_INTERVAL_S,
        }

    async def configure_streams(self) -> None:
        if self.firmware_version is not None and self.firmware_version < MESSAGE_INTERVAL_SINCE:
            await self._request_data_streams()  # SET_MESSAGE_INTERVAL came with ArduPilot 4.0
            return
        refused = (mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_FAILED)
        for message_id, interval_s in self._intervals_s().items():
            result = await self.command(f"message interval of {_message_name(message_id)}",
                                        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                        (float(message_id), float(round(interval_s * 1e6))), allow=refused)
            if not result.accepted:
                logger.info("%s: %s; requesting data streams instead", self.vehicle.name, result)
                await self._request_data_streams()
                return

    async def _request_data_streams(self) -> None:
        """REQUEST_DATA_STREAM for the groups that carry our messages (no ACK: wait for ATTITUDE, which
        comes before the EKF has an origin and sends LOCAL_POSITION_NED)."""
        v = self.vehicle
        arrived = v.when(telemetry_arrived, timeout_s=STREAM_START_TIMEOUT_S,
                         what="ATTITUDE after REQUEST_DATA_STREAM")
        position_hz = max(1, round(1.0 / self.settings.position_interval_s))
        groups = ((mavlink.MAV_DATA_STREAM_POSITION, position_hz),
                  (mavlink.MAV_DATA_STREAM_EXTRA1, round(1.0 / ATTITUDE_INTERVAL_S)),
                  (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, round(1.0 / STATUS_INTERVAL_S)))
        try:
            for stream_id, rate_hz in groups:
                v.send(mavlink.MAVLink_request_data_stream_message(v.system_id, v.component_id, stream_id, rate_hz, 1))
            await arrived
        finally:
            forget_wait(arrived)

    @property
    def readiness(self) -> tuple[ReadinessStep, ...]:
        """ATTITUDE, a 3D fix, the EKF origin (GPS_GLOBAL_ORIGIN: LOCAL_POSITION_NED is relative to it and
        comes only after it), then LOCAL_POSITION_NED; ArduCopter arms some 20 s later still."""
        return (ReadinessStep("telemetry", telemetry_arrived),
                ReadinessStep("GPS 3D fix", lambda v: v.gps_fix_type >= mavlink.GPS_FIX_TYPE_3D_FIX),
                ReadinessStep("EKF origin", lambda v: v.gps_origin is not None),
                ReadinessStep("position estimate", position_estimate))

    async def take_off(self, z_d_m: float) -> None:
        v = self.vehicle
        await self.set_mode(self.external_mode)
        await self.arm()
        assert v.pos_m is not None
        # ArduCopter sets home where it arms, and takes off to param7 m above home.
        above_home_m = z_d_m - float(v.pos_m[2])
        await self.command(f"takeoff to {above_home_m:.1f} m", mavlink.MAV_CMD_NAV_TAKEOFF,
                           (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, above_home_m))
        xy = v.pos_m[:2].copy()
        await self.wait_altitude(z_d_m, abs(above_home_m) / VERTICAL_SPEED_FLOOR_MPS + TAKEOFF_MARGIN_S)
        v.stream_setpoints(hold_source(np.array([xy[0], xy[1], z_d_m])), rate_hz=self.settings.setpoint_rate_hz)
        self.engage()


def _message_name(message_id: int) -> str:
    cls = mavlink.mavlink_map.get(message_id)
    return cls.msgname if cls is not None else f"message {message_id}"
