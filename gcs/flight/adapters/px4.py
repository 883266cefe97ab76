"""The PX4 adapter, after the PX4 user guide, "Offboard Mode".

The vehicle must already receive a setpoint stream (> 2 Hz) before it is switched to
OFFBOARD or armed in it, and leaves OFFBOARD when the stream stops (COM_OF_LOSS_T). Local
setpoints only in MAV_FRAME_LOCAL_NED or MAV_FRAME_BODY_NED. Sequence: raise the
LOCAL_POSITION_NED rate (MAV_CMD_SET_MESSAGE_INTERVAL; PX4 streams telemetry unasked),
stream a hold setpoint for ``OFFBOARD_PRESTREAM_S`` (the v1.16 guide's "more than a
second"), MAV_CMD_DO_SET_MODE OFFBOARD (main mode 6 in custom_mode bits 16-23; retried
while TEMPORARILY_REJECTED, the answer while PX4 has not seen the stream yet), then either

* ``px4_takeoff="offboard"`` (default): arm in OFFBOARD and climb on a ramp setpoint
  (``climb_speed_mps``, velocity fed forward) to z_d: one mode change fewer, and the ground
  station shapes the whole climb; or
* ``px4_takeoff="auto"``: arm, MAV_CMD_NAV_TAKEOFF (param7 an AMSL altitude) through
  AUTO.TAKEOFF (main 4, sub 2) into AUTO.LOITER at z_d, and only then stream and switch to
  OFFBOARD, as MAVSDK's offboard examples do.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from gcs.flight.adapters.base import (DEFAULT_SETTINGS, MODE_CHANGE_TIMEOUT_S, TAKEOFF_MARGIN_S,
                                      VERTICAL_SPEED_FLOOR_MPS, AutopilotAdapter, CommandRefused, FlightSettings,
                                      UnsupportedAutopilot, climb_source, hold_source, problem_if_disarmed)
from gcs.flight.vehicle import Vehicle
from protocol import px4
from protocol.dialect import mavlink
from protocol.px4 import PX4

logger = logging.getLogger(__name__)

OFFBOARD_PRESTREAM_S = 1.5  # PX4 user guide (v1.16): the stream for more than a second before OFFBOARD
OFFBOARD_ATTEMPTS = 4
OFFBOARD_RETRY_S = 0.5  # vehicle time between two OFFBOARD requests
AMSL_WAIT_S = 5.0  # vehicle time: PX4 streams GLOBAL_POSITION_INT at 5 Hz or more once it has a position


class Px4Adapter(AutopilotAdapter):
    """PX4: OFFBOARD after a setpoint stream; climb in OFFBOARD, or AUTO.TAKEOFF then OFFBOARD."""

    facts = PX4

    def __init__(self, vehicle: Vehicle, settings: FlightSettings = DEFAULT_SETTINGS) -> None:
        if settings.setpoint_rate_hz <= px4.MIN_SETPOINT_RATE_HZ:
            raise UnsupportedAutopilot(f"{vehicle.name}: PX4 leaves OFFBOARD below {px4.MIN_SETPOINT_RATE_HZ:g} Hz "
                                       f"of setpoints; {settings.setpoint_rate_hz:g} Hz is too slow")
        super().__init__(vehicle, settings)

    def land_params(self) -> tuple[float, ...]:
        # NaN: land here, keep the heading and altitude reference (MAV_CMD_NAV_LAND).
        return (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan)

    async def configure_streams(self) -> None:
        interval_us = round(self.settings.position_interval_s * 1e6)
        result = await self.command("LOCAL_POSITION_NED rate", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                    (float(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED), float(interval_us)),
                                    allow=(mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED,
                                           mavlink.MAV_RESULT_FAILED))
        if not result.accepted:
            logger.warning("%s: %s; flying on PX4's default LOCAL_POSITION_NED rate", self.vehicle.name, result)

    async def enter_offboard(self, hold_m: np.ndarray) -> None:
        """Stream a hold setpoint at ``hold_m`` (fleet frame), then OFFBOARD; the stream goes on.

        PX4 answers TEMPORARILY_REJECTED until its commander has seen the stream; that is
        retried ``OFFBOARD_ATTEMPTS`` times, ``OFFBOARD_RETRY_S`` of vehicle time apart.
        """
        v = self.vehicle
        v.stream_setpoints(hold_source(hold_m), rate_hz=self.settings.setpoint_rate_hz)
        await self.wait_vehicle_time(OFFBOARD_PRESTREAM_S)
        for attempt in range(1, OFFBOARD_ATTEMPTS + 1):
            try:
                await self.set_mode(self.external_mode)
                return
            except CommandRefused as exc:
                if exc.result.result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED or attempt == OFFBOARD_ATTEMPTS:
                    raise
                logger.info("%s: OFFBOARD rejected (attempt %d of %d), streaming on", v.name, attempt,
                            OFFBOARD_ATTEMPTS)
            await self.wait_vehicle_time(OFFBOARD_RETRY_S)

    async def take_off(self, z_d_m: float) -> None:
        v = self.vehicle
        assert v.pos_m is not None
        start = v.pos_m.copy()
        if self.settings.px4_takeoff == "auto":
            await self._auto_takeoff(z_d_m)
            assert v.pos_m is not None
            await self.enter_offboard(np.array([v.pos_m[0], v.pos_m[1], z_d_m]))
            await self.wait_altitude(z_d_m, TAKEOFF_MARGIN_S)
        else:
            await self.enter_offboard(start)
            await self.arm()
            assert v.time_s is not None
            speed = self.settings.climb_speed_mps
            v.stream_setpoints(climb_source(start, z_d_m, speed, v.time_s), rate_hz=self.settings.setpoint_rate_hz)
            await self.wait_altitude(z_d_m, abs(z_d_m - start[2]) / speed + TAKEOFF_MARGIN_S)
        self.engage()

    async def _auto_takeoff(self, z_d_m: float) -> None:
        """Arm, MAV_CMD_NAV_TAKEOFF to z_d (param7 AMSL), wait until PX4 holds there (AUTO.LOITER)."""
        v = self.vehicle
        assert v.pos_m is not None
        # The first GLOBAL_POSITION_INT may come after the local position the readiness steps wait for.
        await v.when(lambda v: v.global_position is not None or v.home is not None, timeout_s=AMSL_WAIT_S,
                     what="GLOBAL_POSITION_INT or HOME_POSITION (the AMSL altitude of MAV_CMD_NAV_TAKEOFF)")
        climb_m = z_d_m - v.pos_m[2]
        if v.global_position is not None:
            target_amsl_m = v.global_position.alt_m + climb_m
        else:
            assert v.home is not None
            target_amsl_m = v.home.alt_m + (z_d_m - self.home_altitude_m)
        await self.arm()
        await self.command(f"takeoff to {target_amsl_m:.1f} m AMSL", mavlink.MAV_CMD_NAV_TAKEOFF,
                           (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, target_amsl_m))  # NaN: here, this heading
        loiter = self.custom_mode_of(px4.LOITER_MODE)
        await self.wait_altitude(z_d_m, abs(climb_m) / VERTICAL_SPEED_FLOOR_MPS + TAKEOFF_MARGIN_S, problem_if_disarmed)
        await v.when(lambda v: v.custom_mode == loiter, timeout_s=MODE_CHANGE_TIMEOUT_S, what=f"mode {px4.LOITER_MODE}",
                     problem=problem_if_disarmed)
