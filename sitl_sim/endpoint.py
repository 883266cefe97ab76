"""One simulated vehicle on the wire: its link, and the dispatch of what arrives on it.

The endpoint holds the vehicle's link and hands each decoded message to the part that
answers it: commands (:mod:`sitl_sim.commands`), setpoints (:mod:`sitl_sim.setpoints`),
parameters (:mod:`sitl_sim.param_server`), stream requests (:mod:`sitl_sim.streams`),
missions, fences and rally points (:mod:`sitl_sim.mission_server`), FTP (:mod:`sitl_sim.ftp`),
ADS-B traffic (ADSB_VEHICLE from a receiver on its link, or :meth:`VehicleEndpoint.hear_adsb` from
the fleet's world, forwarded as the family does, :class:`sitl_sim.traffic.AdsbRelay`: at once, or
as the ADSB_VEHICLE stream once asked for); the reports of a target to follow (FOLLOW_TARGET,
GLOBAL_POSITION_INT: :mod:`sitl_sim.follow`);
it sends their replies, the autopilot's events as STATUSTEXT,
and on every tick the telemetry that is due (:mod:`sitl_sim.telemetry`, built from the
fleet's state, which the endpoint reads and never integrates). What differs between
autopilot families is the autopilot's :attr:`~sitl_sim.autopilot.Autopilot.facts`; the
endpoint itself has no family branch.

When the fleet signs (``sitl-fleet --signing-key``), the links drop unsigned commands before
they reach the endpoint; the endpoint only tells the ground station, in one STATUSTEXT every
:data:`SIGNING_REPORT_INTERVAL_S` at most, how many packets were dropped.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from protocol.autopilot_family import MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic, ned_to_enu, used_fields
from protocol.link import Link
from protocol.mission import MISSION
from protocol.track_report import TrackReport, adsb_vehicle_message, report_from_message, report_problem
from sitl_sim.autopilot import Autopilot, Target
from sitl_sim.battery import Battery
from sitl_sim.commands import CommandHandler, follow_up_message
from sitl_sim.follow import TargetFix
from sitl_sim.frame_batch import FrameBatch
from sitl_sim.ftp import ftp_reply
from sitl_sim.links import LinkGroup
from sitl_sim.mission_runner import item_position_enu
from sitl_sim.mission_server import MissionItem, MissionServer
from sitl_sim.param_server import ParamServer
from sitl_sim.shared_port import PortVoice
from sitl_sim.setpoints import BadCoordinates, global_target, local_target
from sitl_sim.streams import DUE_TOLERANCE_S, StreamSchedule
from sitl_sim.telemetry import PhysicalState, VehicleTelemetry
from sitl_sim.traffic import AdsbRelay

# At most one STATUSTEXT about packets dropped for their signature per this much sim time
# (one per packet would flood the link a ground station without the key is reading); the
# count is looked at every SIGNING_CHECK_INTERVAL_S, not every tick.
SIGNING_REPORT_INTERVAL_S = 5.0
SIGNING_CHECK_INTERVAL_S = 0.5
STATUSTEXT_LEN = 50
GUIDED_ITEM_IDS = frozenset({M.MAVLINK_MSG_ID_MISSION_ITEM, M.MAVLINK_MSG_ID_MISSION_ITEM_INT})


class VehicleEndpoint:
    """MAVLink face of one vehicle: its system id, its link, and who answers what.

    Args:
        autopilot: the vehicle's personality.
        link: its link (or the UDP and TCP links of one vehicle, or its voice on a shared port).
        fleet_origin: geodetic origin of the fleet frame.
        clock: sim time now, s.
        read_state: the vehicle's row of the latest telemetry snapshot.
        default_intervals_s: message id -> interval streamed unasked, s (None: the family's).
        read_consumed_mah: the charge the fleet has drawn from its battery, mAh.
        fleet_index: the vehicle's row in the fleet's arrays, where a batch finds its telemetry.

    Parts: :attr:`telemetry` (message builders; the fleet sets ``telemetry.reference``),
    :attr:`streams` (rates and due times), :attr:`commands`, :attr:`param_server`.
    """

    def __init__(self, *, autopilot: Autopilot, link: Link | LinkGroup | PortVoice, fleet_origin: GeoPoint,
                 clock: Callable[[], float], read_state: Callable[[], PhysicalState],
                 default_intervals_s: Mapping[int, float] | None = None,
                 read_consumed_mah: Callable[[], float] | None = None, fleet_index: int = 0) -> None:
        self.autopilot = autopilot
        self.fleet_index = fleet_index  # its row in the fleet's arrays (sitl_sim.telemetry.FleetTelemetry)
        self.link = link
        self.sysid = autopilot.system_id
        self.fleet_origin = fleet_origin
        self.home_enu_m = autopilot.home_enu_m
        lat, lon, alt = enu_to_geodetic(self.home_enu_m, fleet_origin)
        self.home = GeoPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt))
        self.clock = clock
        self.read_state = read_state
        self.rejected_packets = 0
        self._signing_rejects_reported = 0
        self._next_signing_report_s = 0.0
        facts = autopilot.facts
        self._local_frames = facts.local_frames  # read on every setpoint
        self._global_frames = facts.global_frames
        self.telemetry = VehicleTelemetry(autopilot=autopilot, home=self.home, home_enu_m=self.home_enu_m,
                                          battery=Battery(read_consumed_mah))
        self.adsb = AdsbRelay(facts.adsb_forwarding)
        self.adsb_forwarded = 0  # ADSB_VEHICLE messages sent
        builders = self.telemetry.builders
        # Both have the stream (PX4 ACKs its interval too); only a streaming family has anything for it.
        builders[M.MAVLINK_MSG_ID_ADSB_VEHICLE] = self._adsb_stream
        self._batch: FrameBatch | None = None  # the tick's batch, while send_due sends through one
        # The batched streams' reservations, keyed as StreamSchedule.send_due's ``defer`` (made once, not per tick).
        self._deferred: dict[int, Callable[[float], bool]] = {
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._reserve_local_position,
            M.MAVLINK_MSG_ID_ATTITUDE: self._reserve_attitude}
        self.streams = StreamSchedule(
            defaults_s=default_intervals_s if default_intervals_s is not None else facts.default_intervals_s,
            builders=builders, clock=clock, say=lambda text: autopilot.say(M.MAV_SEVERITY_WARNING, text),
            stream_groups=facts.stream_groups)
        autopilot.params.on_change(self.streams.set_group_rate_from_param)
        self.commands = CommandHandler(autopilot=autopilot, home_alt_amsl_m=self.home.alt_m, streams=self.streams,
                                       buildable=builders, fleet_origin=fleet_origin,
                                       read_pos_m=lambda: read_state().pos_m)
        self.param_server = ParamServer(table=autopilot.params, encoding=facts.param_encoding, warn=self._warn,
                                        unknown_error=facts.unknown_param_error)
        self.mission = MissionServer(facts=facts.mission, home=self.home, say=autopilot.say)
        autopilot.attach_mission(self.mission, lambda item: item_position_enu(item, fleet_origin=fleet_origin,
                                                                              home_alt_amsl_m=self.home.alt_m))
        self._handlers: dict[int, Callable[[M.MAVLink_message], None]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_local_target,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_global_target,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            **{msg_id: self._on_mission for msg_id in MissionServer.message_ids},
            M.MAVLINK_MSG_ID_PING: self._on_ping,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
            M.MAVLINK_MSG_ID_ADSB_VEHICLE: self._on_adsb_vehicle,
            M.MAVLINK_MSG_ID_FOLLOW_TARGET: self._on_target_report,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._on_target_report,
        }

    # Set by the fleet when the vehicle signs: packets its links dropped for their signature so far.
    count_signing_rejects: Callable[[], int] | None = None

    # ----- receiving -----
    def on_message(self, msg: M.MAVLink_message) -> None:
        """Link callback: dispatch one decoded message addressed to this vehicle."""
        handler = self._handlers.get(msg.get_msgId())
        if handler is None:
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        handler(msg)

    def _on_heartbeat(self, msg: M.MAVLink_message) -> None:
        # A ground station's heartbeat feeds the GCS failsafe (the autopilot decides whose counts).
        # With signing on, HEARTBEAT is read unsigned, but only a signed one may hold the failsafe
        # off: else anyone on the network could keep a vehicle whose GCS is gone from landing.
        if msg.get_srcSystem() == self.sysid:
            return
        if self.link.mav.signing.secret_key is not None and not msg.get_signed():
            return
        self.autopilot.heard_heartbeat(msg.get_srcSystem())

    def _send_ack(self, msg: M.MAVLink_message, command: int, result: int) -> None:
        self.link.send(M.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                     msg.get_srcComponent()))

    def _on_command_long(self, msg: M.MAVLink_message) -> None:
        self._answer_command(msg, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                   msg.param7))

    def _on_command_int(self, msg: M.MAVLink_message) -> None:
        frames = self.autopilot.facts.command_int_frames
        if frames is not None and msg.frame not in frames:
            self._send_ack(msg, msg.command, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME)
            return
        self._answer_command(msg, (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                                   msg.z), frame=msg.frame)

    def _answer_command(self, msg: M.MAVLink_message, params: tuple[float, ...], *, frame: int | None = None) -> None:
        """Run the command, send its one ACK, then the message it asked for, then its STATUSTEXTs."""
        self._send_ack(msg, msg.command, self.commands.run(msg.command, params, frame=frame))
        requested = follow_up_message(msg.command, params)
        if requested in self.telemetry.builders:
            reply = self.telemetry.builders[requested](self.clock(), self.read_state())
            if reply is not None:  # asked for what it has not yet (an EKF origin before it has one): ACCEPTED, no reply
                self.link.send(reply)
        self.flush_events()

    def _on_set_mode(self, msg: M.MAVLink_message) -> None:
        result = self.commands.run_set_mode(msg.custom_mode)
        if result is not None:
            # ArduPilot answers SET_MODE with a COMMAND_ACK for DO_SET_MODE; PX4 does too.
            self._send_ack(msg, M.MAV_CMD_DO_SET_MODE, result)
        self.flush_events()

    def _on_local_target(self, msg: M.MAVLink_message) -> None:
        if msg.coordinate_frame not in self._local_frames:
            self._refuse_setpoint(f"Setpoint frame {msg.coordinate_frame} unsupported")
            return
        target = local_target(msg, used_fields(msg.type_mask), self.home_enu_m, self.read_state)
        if not self.autopilot.offer_target(target):
            self._refuse_setpoint(None)

    def offer_local_target(self, target: Target) -> None:
        """A LOCAL_NED setpoint addressed to this vehicle, converted with its batch (:mod:`sitl_sim.setpoint_batch`:
        the frame is one the family takes, the values sane): what :meth:`_on_local_target` does with it."""
        if not self.autopilot.offer_sane_target(target):
            self._refuse_setpoint(None)

    def _on_global_target(self, msg: M.MAVLink_message) -> None:
        if msg.coordinate_frame not in self._global_frames:
            self._refuse_setpoint(f"Setpoint frame {msg.coordinate_frame} unsupported")
            return
        try:
            target = global_target(msg, used_fields(msg.type_mask), home_alt_m=self.home.alt_m,
                                   fleet_origin=self.fleet_origin)
        except BadCoordinates:
            self._refuse_setpoint("Setpoint rejected: bad coordinates")
            return
        if not self.autopilot.offer_target(target):
            self._refuse_setpoint(None)

    def _refuse_setpoint(self, text: str | None) -> None:
        """Refuse a setpoint: count it, say ``text`` about it (if any) and send the pending STATUSTEXTs."""
        self.rejected_packets += 1
        if text is not None:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, text)
        self.flush_events()

    def _warn(self, text: str) -> None:
        """Tell the ground station ``text`` at once (a STATUSTEXT warning, after any pending ones)."""
        self.autopilot.say(M.MAV_SEVERITY_WARNING, text)
        self.flush_events()

    def _on_param_request_list(self, msg: M.MAVLink_message) -> None:
        for reply in self.param_server.all_values():
            self.link.send(reply)

    def _on_param_request_read(self, msg: M.MAVLink_message) -> None:
        reply = self.param_server.read(msg)
        if reply is not None:
            self.link.send(reply)

    def _on_param_set(self, msg: M.MAVLink_message) -> None:
        reply = self.param_server.set(msg)
        if reply is not None:
            self.link.send(reply)

    def _on_request_data_stream(self, msg: M.MAVLink_message) -> None:
        self.streams.request_data_stream(msg, self.autopilot.params)

    def _on_timesync(self, msg: M.MAVLink_message) -> None:
        if msg.tc1 == 0:
            self.link.send(M.MAVLink_timesync_message(int(self.clock() * 1e9), msg.ts1))

    def _on_ping(self, msg: M.MAVLink_message) -> None:
        # A ping request (target 0/0) is answered with the same time and sequence, addressed back.
        if msg.target_system == 0 and msg.target_component == 0:
            self.link.send(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_ftp(self, msg: M.MAVLink_message) -> None:
        self.link.send(ftp_reply(msg))

    def _on_target_report(self, msg: M.MAVLink_message) -> None:
        # Decoded as the ground station decodes them (protocol.track_report); what no track can use,
        # and the (0, 0) a sender without a fix puts in, is dropped as AP_Follow drops it.
        report = report_from_message(msg)
        if report is None or report_problem(report) is not None or (report.lat_deg == 0 and report.lon_deg == 0):
            return
        fix = TargetFix(pos_enu_m=report.pos_enu_m(self.fleet_origin), vel_enu_mps=report.vel_enu_mps(),
                        heading_rad=_heading_rad(msg), received_s=self.clock(), source=report.source,
                        vel_field_enu_mps=_vel_field_enu_mps(msg))
        self.autopilot.hear_target(fix, msg.get_srcSystem())

    def _on_mission(self, msg: M.MAVLink_message) -> None:
        if self.mission.facts.guided_item_goto and getattr(msg, "current", 0) == 2 \
                and msg.mission_type == MISSION and msg.get_msgId() in GUIDED_ITEM_IDS:
            self.link.send(self._guided_item(msg))
        else:
            for reply in self.mission.handle(msg, self.clock()):
                self.link.send(reply)
        self.flush_events()

    def _guided_item(self, msg: M.MAVLink_message) -> M.MAVLink_message:
        """ArduPilot's GUIDED go-to by a MISSION_ITEM(_INT) with current 2: a NAV_WAYPOINT flown to in
        GUIDED (ModeAuto::do_guided), ACCEPTED; anything else, or outside GUIDED, MAV_MISSION_ERROR."""
        item = MissionItem.from_message(msg)
        point = item_position_enu(item, fleet_origin=self.fleet_origin, home_alt_amsl_m=self.home.alt_m)
        ok = item.command == M.MAV_CMD_NAV_WAYPOINT and point is not None and self.autopilot.guided_goto(point)
        return M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                             M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR, MISSION)

    def _on_adsb_vehicle(self, msg: M.MAVLink_message) -> None:
        # An ADS-B receiver speaks MAVLink on one of the autopilot's ports: what it sends is what it heard.
        self.hear_adsb([report_from_message(msg)], self.clock())

    # ----- sending -----
    def hear_adsb(self, reports: list[TrackReport], now_s: float) -> None:
        """The vehicle's ADS-B receiver hears ``reports`` at sim time ``now_s``: a family that forwards as it
        hears sends them at once; a streaming one when its ADSB_VEHICLE stream is due."""
        self.adsb.heard(reports, now_s)
        kept_flags = self.adsb.forwarding.kept_flags
        for report in self.adsb.fresh():
            msg = adsb_vehicle_message(self.link.mav, report)
            if kept_flags is not None:
                msg.flags &= kept_flags
            self.link.send(msg)
            self.adsb_forwarded += 1

    def _adsb_stream(self, now_s: float, state: PhysicalState) -> M.MAVLink_message | None:
        report = self.adsb.next_report(now_s)
        if report is None:
            return None
        self.adsb_forwarded += 1
        return adsb_vehicle_message(self.link.mav, report)

    def flush_events(self, send: Callable[[M.MAVLink_message], None] | None = None) -> None:
        """Send the autopilot's pending events as STATUSTEXT (through ``send``, default the link's)."""
        ap = self.autopilot
        send = send or self.link.send
        for severity, text in ap.events:
            send(M.MAVLink_statustext_message(severity, text.encode()[:STATUSTEXT_LEN]))
        ap.events.clear()

    def send_due(self, now_s: float, state: PhysicalState, *, reports_only: bool = False,
                 batch: FrameBatch | None = None) -> None:
        """Send pending STATUSTEXTs, then every stream whose interval has elapsed; with
        ``reports_only``, only the HEARTBEAT and position reports (a later call sends the rest).
        The STATUSTEXTs go first so that a mode change's reason comes before the HEARTBEAT showing it.

        With ``batch`` everything goes through it, in the same order: LOCAL_POSITION_NED and ATTITUDE
        to be packed with the fleet's (:mod:`sitl_sim.frame_batch`), the rest packed now; the batch's
        flush sends them."""
        if batch is None:
            send = self.link.send
            defer = None
        else:
            self._batch = batch
            send = self._send_batched
            defer = self._deferred
        if not reports_only and self.count_signing_rejects is not None and now_s >= self._next_signing_report_s:
            self._say_signing_rejects(now_s)
        if not reports_only and now_s >= self.mission.next_poll_s:  # re-requests, timeouts, MISSION_CURRENT
            for reply in self.mission.poll(now_s):
                send(reply)
        if self.autopilot.events:
            self.flush_events(send)
        streams = self.streams
        # The schedule's own test, inline: on every other tick nothing is due, and a call costs more than the test.
        if now_s >= streams.next_due_s - DUE_TOLERANCE_S:
            streams.send_due(now_s, state, send, reports_only, defer)

    def _send_batched(self, msg: M.MAVLink_message) -> None:
        assert self._batch is not None
        self._batch.send(self.link, msg)

    def _reserve_local_position(self, now_s: float) -> bool:
        if not self.telemetry.has_local_position(now_s):
            return False  # before the EKF origin, as the builder's None
        assert self._batch is not None
        self._batch.reserve(self.link, self.fleet_index, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        return True

    def _reserve_attitude(self, now_s: float) -> bool:
        assert self._batch is not None
        self._batch.reserve(self.link, self.fleet_index, M.MAVLINK_MSG_ID_ATTITUDE)
        return True

    def _say_signing_rejects(self, now_s: float) -> None:
        """Say how many unsigned, wrongly signed or replayed packets were dropped since the last report."""
        assert self.count_signing_rejects is not None
        total = self.count_signing_rejects()
        if total > self._signing_rejects_reported:
            self.autopilot.say(M.MAV_SEVERITY_WARNING, f"Signing: rejected {total - self._signing_rejects_reported} "
                                                       "unsigned/bad packets")
            self._signing_rejects_reported = total
            self._next_signing_report_s = now_s + SIGNING_REPORT_INTERVAL_S
        else:
            self._next_signing_report_s = now_s + SIGNING_CHECK_INTERVAL_S


_FOLLOW_TARGET_ATTITUDE = 1 << 3  # FOLLOW_TARGET.est_capabilities: attitude_q holds an estimate


def _vel_field_enu_mps(msg: M.MAVLink_message) -> np.ndarray | None:
    """FOLLOW_TARGET's velocity field in the fleet frame whatever its est_capabilities say (None: not finite)."""
    if msg.get_msgId() != M.MAVLINK_MSG_ID_FOLLOW_TARGET or not all(map(math.isfinite, msg.vel)):
        return None
    return ned_to_enu(np.array(msg.vel, float))


def _heading_rad(msg: M.MAVLink_message) -> float | None:
    """The heading a target report carries, from north clockwise (None: unknown): GLOBAL_POSITION_INT's
    ``hdg``, FOLLOW_TARGET's attitude quaternion's yaw when its est_capabilities say it holds one."""
    if msg.get_msgId() == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        return math.radians(msg.hdg * 0.01) if msg.hdg <= 36000 else None
    if not msg.est_capabilities & _FOLLOW_TARGET_ATTITUDE:
        return None
    w, x, y, z = msg.attitude_q
    heading = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return heading if math.isfinite(heading) else None
