"""The live world on the fleet's links: its scripted senders' reports sent in sim time.

:class:`FleetWorld` runs inside the fleet's tick (:meth:`sitl_sim.fleet.SitlFleet.tick`), so the
world keeps the fleet's time at any ``--speedup`` and in lock-step. Its clock starts at a fixed sim
time, or (``start_altitude_m``) at the first tick at which every vehicle of the fleet is armed and
within :data:`START_ALTITUDE_TOLERANCE_M` of that altitude: the moment a ground station that took
them off starts its formation, the time origin of the scenario's target and obstacles, so a
scenario's traffic meets the formation where it does offline (``gcs simulate``). Nothing is sent
before.

What goes where:

* ADS-B traffic (ADSB_VEHICLE) is heard by every vehicle's ADS-B receiver and forwarded by its
  autopilot, from the vehicle's own ids, as its family does (:meth:`sitl_sim.endpoint.VehicleEndpoint.hear_adsb`,
  :class:`sitl_sim.traffic.AdsbRelay`): a ground station connected to three vehicles hears each
  aircraft from all three (an ArduCopter only once asked for its ADSB_VEHICLE stream).
* A MAVLink sender (a non-formation vehicle's or tracker's GLOBAL_POSITION_INT, a target's
  FOLLOW_TARGET) sends from its own system id, unsigned (it has no key of the fleet's), once per
  report on the link of the fleet's first vehicle (to the peers it answers and every ``--out``);
  every vehicle also hears it, as the radio network would carry it to them. It sends no HEARTBEAT,
  so no ground station takes it for an autopilot of its formation.

A vehicle whose radio is down (``--kill``, ``--outage``) forwards nothing and hears nothing.
"""
from __future__ import annotations

import logging
from collections.abc import Sequence

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.track_report import (SOURCE_ADSB, SOURCE_FOLLOW_TARGET, TrackReport, follow_target_message,
                                   global_position_int_message)
from sitl_sim.endpoint import VehicleEndpoint
from sitl_sim.traffic import ScriptedSender, TrafficError, WorldSchedule

logger = logging.getLogger(__name__)

# The ground station's altitude tolerance at take-off (gcs.flight.adapters.base.DEFAULT_ALTITUDE_TOLERANCE_M).
START_ALTITUDE_TOLERANCE_M = 0.2


def sender_component(source: str) -> int:
    """The component a MAVLink sender's messages come from: a follow-me app (QGroundControl, MAVSDK)
    sends FOLLOW_TARGET as a ground station does; a vehicle or tracker, from its autopilot."""
    return M.MAV_COMP_ID_MISSIONPLANNER if source == SOURCE_FOLLOW_TARGET else M.MAV_COMP_ID_AUTOPILOT1


def sender_message(mav: M.MAVLink, report: TrackReport, *, origin: GeoPoint) -> M.MAVLink_message:
    """The message a MAVLink sender (not ADS-B) sends for ``report``: FOLLOW_TARGET, or
    GLOBAL_POSITION_INT with its height above the fleet origin as ``relative_alt``; its time
    field is the report's sample time (the sender's clock), ms."""
    assert report.sample_time_s is not None
    ms = round(report.sample_time_s * 1e3)
    if report.source == SOURCE_FOLLOW_TARGET:
        return follow_target_message(mav, report, timestamp_ms=ms)
    return global_position_int_message(mav, report, time_boot_ms=ms, relative_alt_m=report.alt_amsl_m - origin.alt_m)


def sender_packer(sender: ScriptedSender) -> M.MAVLink:
    """A MAVLink 2 packer with the sender's own ids and sequence."""
    mav = M.MAVLink(None, srcSystem=sender.ident, srcComponent=sender_component(sender.source))
    mav.WIRE_PROTOCOL_VERSION = "2.0"
    return mav


def pack(mav: M.MAVLink, msg: M.MAVLink_message) -> bytes:
    """Pack ``msg`` with ``mav``'s ids and next sequence number (``msg`` then carries them, as if received)."""
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) & 0xFF
    return buf


class FleetWorld:
    """The scripted senders of one fleet, sent on its links in its sim time.

    Args:
        senders: the world's senders.
        endpoints: the fleet's vehicles, in order; the first one's link carries the MAVLink senders.
        origin: the fleet frame's geodetic origin.
        start_s: sim time at which the world's clock starts; None: see ``start_altitude_m``.
        start_altitude_m: with ``start_s`` None, start when every vehicle is armed at this height above
            the origin (the scenario's z_d).
    """

    def __init__(self, senders: Sequence[ScriptedSender], endpoints: Sequence[VehicleEndpoint], *, origin: GeoPoint,
                 start_s: float | None = 0.0, start_altitude_m: float | None = None) -> None:
        if start_s is None and start_altitude_m is None:
            raise TrafficError("the live world needs a start time or a start altitude")
        taken = {e.sysid for e in endpoints}
        for sender in senders:
            if sender.source != SOURCE_ADSB and sender.ident in taken:
                raise TrafficError(f"{sender.label}: system id {sender.ident} is a vehicle of the fleet")
        self.schedule = WorldSchedule(senders, origin)
        self.endpoints = tuple(endpoints)
        self.origin = origin
        self.start_s = start_s
        self.start_altitude_m = start_altitude_m
        self._packers = {id(s): sender_packer(s) for s in senders if s.source != SOURCE_ADSB}
        self.sent = 0  # messages the MAVLink senders sent

    def _started(self, now_s: float, heights_m: Sequence[float], armed: Sequence[bool]) -> bool:
        if self.start_s is None:
            assert self.start_altitude_m is not None
            z_d = self.start_altitude_m
            if not all(a and abs(h - z_d) <= START_ALTITUDE_TOLERANCE_M for a, h in zip(armed, heights_m)):
                return False
            self.start_s = now_s
            logger.warning("live world: starts at %.2f s of sim time, every vehicle armed at %g m; %d senders",
                           now_s, z_d, len(self.schedule.senders))
        return now_s >= self.start_s

    def tick(self, now_s: float, *, heights_m: Sequence[float], armed: Sequence[bool],
             radio_up: Sequence[bool]) -> None:
        """Send what is due at sim time ``now_s`` (after the physics of the tick): ``heights_m`` and
        ``armed`` are the vehicles' (for the start), ``radio_up`` says who can send and hear."""
        if not self._started(now_s, heights_m, armed):
            return
        assert self.start_s is not None
        due = self.schedule.due(now_s - self.start_s, sample_time_s=now_s)
        adsb = [d.report for d in due if d.sender.source == SOURCE_ADSB]
        first = self.endpoints[0]
        for d in due:
            if d.sender.source == SOURCE_ADSB:
                continue
            msg = sender_message(self._packers[id(d.sender)], d.report, origin=self.origin)
            buf = pack(self._packers[id(d.sender)], msg)
            if radio_up[0]:
                first.link.send_bytes(buf)
                self.sent += 1
            for endpoint, up in zip(self.endpoints, radio_up):
                if up:
                    endpoint.on_message(msg)
        if adsb:
            for endpoint, up in zip(self.endpoints, radio_up):
                if up:
                    endpoint.hear_adsb(adsb, now_s)

    def summary(self) -> str:
        """One line: what the world sent."""
        return (f"live world: {len(self.schedule.senders)} senders, {self.sent} MAVLink reports sent, "
                f"{sum(e.adsb_forwarded for e in self.endpoints)} ADSB_VEHICLE forwarded by the vehicles"
                + ("" if self.start_s is not None else "; never started (the fleet never stood armed at "
                   f"{self.start_altitude_m:g} m)"))

