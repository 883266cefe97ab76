"""pymavlink as a ground station (system 255) and as the lead a vehicle follows, on one connection.

The lead's reports (GLOBAL_POSITION_INT or FOLLOW_TARGET, built with :mod:`protocol.track_report`)
go out on the ground station's connection from the lead's own system id, as a router would
forward them, so that the same session flies a sitl-fleet vehicle (``udpout:``), real PX4
(``udpin:``, answering its sender) and real ArduCopter (``tcp:``). Blocking pymavlink: test code only.
"""
from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pymavlink import mavutil

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, geodetic_to_enu
from protocol.param_protocol import ParamEncoding, decode_param_value, encode_param_value
from protocol.track_report import (SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION, TrackReport, follow_target_message,
                                   global_position_int_message)
from tests.interop.mavsdk_client import STEP_TIMEOUT_S

LEAD_SYSID = 42
REPORT_INTERVAL_S = 0.2  # wall


class FollowSession:
    """One vehicle (system ``sysid``) at ``url``; its sim time runs ``speedup`` × wall time."""

    def __init__(self, url: str, *, sysid: int, speedup: float, encoding: ParamEncoding,
                 lead_source: str = SOURCE_GLOBAL_POSITION) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.sysid, self.speedup, self.encoding, self.lead_source = sysid, speedup, encoding, lead_source
        self.position: M.MAVLink_message | None = None
        self.local: M.MAVLink_message | None = None
        self.texts: list[str] = []
        self.home: GeoPoint | None = None
        self.heartbeat: M.MAVLink_message | None = None
        self.lead_enu_m: np.ndarray | None = None  # None: the lead is silent
        self.lead_vel_enu_mps = np.zeros(3)
        self._next_beat = self._next_report = 0.0
        self._boot_s = time.monotonic()
        if not url.startswith("udpin:"):  # a sitl-fleet vehicle answers whoever speaks first
            self._heartbeat()
        self.pump(STEP_TIMEOUT_S * 2, lambda m: m.get_type() == "HEARTBEAT")
        self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
        self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100_000)
        self.pump(STEP_TIMEOUT_S, lambda m: self.home is not None)

    def _heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def pump(self, seconds: float, until: Callable[[M.MAVLink_message], bool] | None = None) -> M.MAVLink_message | None:
        """Heartbeats at 1 Hz of sim time and the lead's reports every REPORT_INTERVAL_S for ``seconds`` (wall); with
        ``until``, the first message of the vehicle it accepts (AssertionError if none comes)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now >= self._next_beat and self.conn.mav is not None:
                self._heartbeat()
                self._next_beat = now + 1.0 / self.speedup  # 1 Hz of sim time: no GCS failsafe, sped up or not
            if now >= self._next_report and self.lead_enu_m is not None:
                self._report(now)
                self._next_report = now + REPORT_INTERVAL_S
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != 1:
                continue
            if msg.get_type() == "GLOBAL_POSITION_INT":
                self.position = msg
                if self.home is None and (msg.lat, msg.lon) != (0, 0):  # (0, 0): no fix yet
                    self.home = GeoPoint(msg.lat * 1e-7, msg.lon * 1e-7, (msg.alt - msg.relative_alt) * 1e-3)
            elif msg.get_type() == "LOCAL_POSITION_NED":
                self.local = msg
            elif msg.get_type() == "STATUSTEXT":
                self.texts.append(msg.text)
            elif msg.get_type() == "HEARTBEAT":
                self.heartbeat = msg
            if until is not None and until(msg):
                return msg
        if until is not None:
            raise AssertionError(f"nothing awaited within {seconds} s; last texts: {self.texts[-5:]}")
        return None

    def walk_lead(self, start_enu_m: np.ndarray, vel_enu_mps: np.ndarray) -> None:
        """The lead reports from ``start_enu_m`` (from home, fleet ENU), moving at ``vel_enu_mps`` in sim time."""
        self.lead_enu_m, self.lead_vel_enu_mps = np.asarray(start_enu_m, float), np.asarray(vel_enu_mps, float)
        self._next_report = 0.0
        self.pump(1.0)

    def silence_lead(self) -> None:
        self.lead_enu_m = None

    def _report(self, now: float) -> None:
        assert self.lead_enu_m is not None and self.home is not None
        self.lead_enu_m = self.lead_enu_m + self.lead_vel_enu_mps * REPORT_INTERVAL_S * self.speedup
        report = TrackReport.from_enu(source=self.lead_source, ident=LEAD_SYSID, pos_enu_m=self.lead_enu_m,
                                      vel_enu_mps=self.lead_vel_enu_mps, origin=self.home)
        clock_ms = int((now - self._boot_s) * 1000 * self.speedup)  # the lead's clock runs in sim time too
        mav = self.conn.mav
        if self.lead_source == SOURCE_FOLLOW_TARGET:
            msg = follow_target_message(mav, report, timestamp_ms=clock_ms)
        else:
            msg = global_position_int_message(mav, report, time_boot_ms=clock_ms, relative_alt_m=self.lead_enu_m[2])
        own = mav.srcSystem, mav.srcComponent
        mav.srcSystem, mav.srcComponent = LEAD_SYSID, 1
        try:
            mav.send(msg)
        finally:
            mav.srcSystem, mav.srcComponent = own

    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG; its COMMAND_ACK's result."""
        self.conn.mav.command_long_send(self.sysid, 1, command, 0, *params, *[0.0] * (7 - len(params)))
        return self.pump(STEP_TIMEOUT_S, lambda m: m.get_type() == "COMMAND_ACK" and m.command == command).result

    def mode(self, *params: float) -> None:
        """DO_SET_MODE ``params``, retried until the HEARTBEAT shows the mode (params[1] is its custom_mode)."""
        deadline = time.monotonic() + STEP_TIMEOUT_S * 3
        while True:
            self.command(M.MAV_CMD_DO_SET_MODE, *params)
            self.pump(1.0)
            if self.heartbeat is not None and self.heartbeat.custom_mode == params[1]:
                return
            assert time.monotonic() < deadline, self.texts[-3:]

    def arm(self) -> None:
        """Arm, retried until the pre-arm checks pass."""
        deadline = time.monotonic() + STEP_TIMEOUT_S * 3
        while self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
            assert time.monotonic() < deadline, self.texts[-3:]
            self.pump(1.0)

    def set_param(self, name: str, value: float, param_type: int = M.MAV_PARAM_TYPE_REAL32) -> float:
        self.conn.mav.param_set_send(self.sysid, 1, name.encode(), encode_param_value(value, param_type, self.encoding),
                                     param_type)
        reply = self.pump(STEP_TIMEOUT_S, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
        return decode_param_value(reply.param_value, reply.param_type, self.encoding)

    def param(self, name: str, *, timeout_s: float = STEP_TIMEOUT_S) -> float | None:
        """The value of ``name`` (None: no PARAM_VALUE within ``timeout_s``)."""
        self.conn.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        try:
            reply = self.pump(timeout_s, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
        except AssertionError:
            return None
        return decode_param_value(reply.param_value, reply.param_type, self.encoding)

    def vehicle_enu_m(self) -> np.ndarray:
        """Where the vehicle is now (fleet ENU, m): east and north from the home this session
        took at the first fix, up as the height above the vehicle's local origin.

        Up is what the firmware holds: PX4's follow task keeps local z at -FLW_TGT_HT. Neither
        the GPS altitude against the first fix nor the height above home (set again at arming)
        is: SIH's altitude estimate moves a metre or two between boot and arming (seen: 1.2 m
        and 1.5 m).
        """
        self.pump(0.5)
        assert self.position is not None and self.home is not None
        p = self.position
        east, north, _ = geodetic_to_enu(p.lat * 1e-7, p.lon * 1e-7, p.alt * 1e-3, self.home).reshape(3)
        assert self.local is not None, "no LOCAL_POSITION_NED from the vehicle"
        return np.array([east, north, -self.local.z])

    def relative_alt_m(self) -> float:
        self.pump(0.2)
        assert self.position is not None
        return self.position.relative_alt * 1e-3
