"""A test's own sender of track messages: FOLLOW_TARGET or ADSB_VEHICLE over a real UDP socket,
played from a script on a clock ``speedup`` times wall time, with bad packets mixed in on request."""
from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from gcs.formation.targets import TargetModel
from protocol.dialect import mavlink
from protocol.frames import GeoPoint
from protocol.track_report import (SOURCE_ADSB, SOURCE_FOLLOW_TARGET, TrackReport, adsb_vehicle_message,
                                   follow_target_message)


@dataclass(kw_only=True)
class TrackSender:
    """Sends ``script``'s position and velocity as ``source`` every 1/rate_hz s of its clock to ``port``.

    ``spoil(k, report)`` may replace the k-th report with a bad one (returns the report to send).
    The script's time is the clock less ``delay_s`` (it holds its first point until then), so that
    it starts moving about when the formation does.
    """

    port: int
    source: str
    ident: int
    script: TargetModel
    origin: GeoPoint
    rate_hz: float
    speedup: float
    spoil: Callable[[int, TrackReport], TrackReport] | None = None
    delay_s: float = 0.0
    sent: int = 0
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def start(self) -> TrackSender:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        sysid = self.ident if self.source == SOURCE_FOLLOW_TARGET else 1
        mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=mavlink.MAV_COMP_ID_USER1)
        mav.robust_parsing = True
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        wall0 = time.monotonic()
        try:
            k = 0
            while not self._stop.is_set():
                t = k / self.rate_hz
                wait = wall0 + t / self.speedup - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    break
                script_t = t - self.delay_s
                report = TrackReport.from_enu(source=self.source, ident=self.ident,
                                              pos_enu_m=self.script.position_m(script_t),
                                              vel_enu_mps=self.script.velocity_mps(script_t), origin=self.origin,
                                              sample_time_s=t if self.source == SOURCE_FOLLOW_TARGET else None)
                if self.spoil is not None:
                    report = self.spoil(k, report)
                if self.source == SOURCE_ADSB:
                    msg = adsb_vehicle_message(mav, report)
                else:
                    msg = follow_target_message(mav, report, timestamp_ms=math.floor(t * 1000))
                sock.sendto(msg.pack(mav), ("127.0.0.1", self.port))
                self.sent += 1
                k += 1
        finally:
            sock.close()
