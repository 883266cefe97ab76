"""The vehicle side of the MAVLink mission protocol: upload, download, clear and the current
item, for mission, fence and rally items, as the autopilot family answers them.

Upload: MISSION_COUNT -> the vehicle requests each item (MISSION_REQUEST_INT, or the legacy
MISSION_REQUEST) -> MISSION_ITEM_INT / MISSION_ITEM -> ... -> MISSION_ACK. The vehicle
re-requests an item that does not come every ``rerequest_interval_s`` and gives the upload up
after ``upload_timeout_s`` without one. Download: MISSION_REQUEST_LIST -> MISSION_COUNT, then
MISSION_REQUEST_INT -> MISSION_ITEM_INT (or the legacy pair) per item, ended by the ground
station's MISSION_ACK. MISSION_CLEAR_ALL -> MISSION_ACK; MISSION_SET_CURRENT -> MISSION_CURRENT.
Every mistake is answered with the MAV_MISSION_RESULT (or STATUSTEXT) the family gives; what
differs between families is its :class:`protocol.mission.MissionFacts`, never a branch on its
name.

Pure logic: :meth:`MissionServer.handle` takes a decoded message and sim time and returns the
replies; :meth:`MissionServer.poll` gives the re-requests, timeouts and periodic
MISSION_CURRENT that are due. STATUSTEXTs go through ``say``. Flying the items is not here.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.mission import (
    ALL_TYPES, FENCE, GLOBAL_FRAMES, MISSION, MISSION_TYPES, POLYGON_VERTEX_COMMANDS, MissionFacts, float_frame,
    int_frame)

Partner = tuple[int, int]
"""(system id, component id) of a ground station."""
UINT16_MAX = 65535
DEG_E7 = 1e7


class State(enum.Enum):
    """What the server is doing: nothing, receiving items, or sending them (stateful downloads only)."""

    IDLE = "idle"
    UPLOAD = "upload"
    DOWNLOAD = "download"


@dataclass(frozen=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT carries it: ``x``, ``y`` are degrees x 1e7 in a global
    frame (else param5, param6 rounded), ``z`` metres in the frame's altitude reference."""

    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    current: bool = False

    @classmethod
    def from_message(cls, msg: M.MAVLink_message) -> MissionItem:
        """The item a MISSION_ITEM_INT or (legacy, degrees as floats) MISSION_ITEM carries."""
        if msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM and msg.frame in GLOBAL_FRAMES:
            x, y = _finite_round(msg.x * DEG_E7), _finite_round(msg.y * DEG_E7)
        else:
            x, y = _finite_round(msg.x), _finite_round(msg.y)
        return cls(frame=msg.frame, command=msg.command, autocontinue=msg.autocontinue,
                   params=(msg.param1, msg.param2, msg.param3, msg.param4), x=x, y=y, z=msg.z,
                   current=bool(msg.current))

    def message(self, *, seq: int, mission_type: int, to: Partner, legacy: bool, int_frames: bool,
                current: bool) -> M.MAVLink_message:
        """MISSION_ITEM_INT (or, ``legacy``, MISSION_ITEM) of this item at ``seq``, addressed ``to``;
        ``int_frames``: a MISSION_ITEM_INT names its global frame with the ``_INT`` number."""
        p1, p2, p3, p4 = self.params
        if legacy:
            frame = float_frame(self.frame)
            scale = DEG_E7 if frame in GLOBAL_FRAMES else 1.0
            return M.MAVLink_mission_item_message(to[0], to[1], seq, frame, self.command, int(current),
                                                  self.autocontinue, p1, p2, p3, p4, self.x / scale, self.y / scale,
                                                  self.z, mission_type)
        frame = int_frame(self.frame) if int_frames else float_frame(self.frame)
        return M.MAVLink_mission_item_int_message(to[0], to[1], seq, frame, self.command, int(current),
                                                  self.autocontinue, p1, p2, p3, p4, self.x, self.y, self.z,
                                                  mission_type)


def _finite_round(value: float) -> int:
    """``value`` rounded into int32 (a NaN or infinite one: 0; the field cannot carry it)."""
    if not math.isfinite(value):
        return 0
    return max(-2**31, min(2**31 - 1, round(value)))


def home_item(home: GeoPoint) -> MissionItem:
    """ArduPilot's mission item 0: a waypoint at home, its altitude AMSL (MAV_FRAME_GLOBAL)."""
    return MissionItem(frame=M.MAV_FRAME_GLOBAL, command=M.MAV_CMD_NAV_WAYPOINT, autocontinue=1,
                       params=(0.0, 0.0, 0.0, 0.0), x=round(home.lat_deg * DEG_E7), y=round(home.lon_deg * DEG_E7),
                       z=home.alt_m)


class MissionServer:
    """One vehicle's mission, fence and rally items and its one open transfer.

    Args:
        facts: how the family answers (:data:`protocol.px4.PX4_MISSION`, ...).
        home: the vehicle's home (ArduPilot's item 0).
        say: ``say(severity, text)`` sends a STATUSTEXT.

    :attr:`items` holds each type's items (read them to fly the mission); :attr:`current_seq`
    the current mission item.
    """

    def __init__(self, *, facts: MissionFacts, home: GeoPoint, say: Callable[[int, str], None]) -> None:
        self.facts = facts
        self.home = home
        self._say = say
        self._home_item = home_item(home)
        self.items: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        if facts.home_is_item_zero:
            self.items[MISSION].append(self._home_item)
        self.current_seq = 0
        self.revision = 0
        """Counts the changes of the stored items (a flying mission or fence knows it is stale)."""
        self.flight_state: int | None = None
        """MISSION_STATE_* of the mission being flown (None: none flown yet)."""
        self.flight_mission_mode: int | None = None
        """MISSION_CURRENT.mission_mode while it flies (None: not in the mission mode)."""
        self._outbox: list[M.MAVLink_message] = []
        self._progress_sent: tuple[int, int, int | None] | None = None
        self.state = State.IDLE
        self._int_mode = True  # PX4's _int_mode: the message kind the ground station spoke last
        self._warned: set[str] = set()
        self._type = MISSION
        self._partner: Partner = (0, 0)
        self._count = 0
        self._next_seq = 0
        self._received: list[MissionItem] = []
        self._last_recv_s = 0.0
        self._last_request_s = 0.0
        self._done_seq = -1  # the last upload's item count, to answer a repeated last item (PX4)
        interval = facts.mission_current_interval_s
        self._next_current_s = interval if interval is not None else math.inf
        self.next_poll_s = self._next_current_s
        """Sim time before which :meth:`poll` has nothing to do (the endpoint tests it each tick)."""
        self._handlers: dict[int, Callable[[M.MAVLink_message, Partner, float], list[M.MAVLink_message]]] = {
            M.MAVLINK_MSG_ID_MISSION_COUNT: self._on_count,
            M.MAVLINK_MSG_ID_MISSION_ITEM: self._on_item,
            M.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._on_item,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_request_list,
            M.MAVLINK_MSG_ID_MISSION_REQUEST: self._on_request,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self._on_request,
            M.MAVLINK_MSG_ID_MISSION_ACK: self._on_ack,
            M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_clear_all,
            M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_set_current,
        }

    message_ids = frozenset({
        M.MAVLINK_MSG_ID_MISSION_COUNT, M.MAVLINK_MSG_ID_MISSION_ITEM, M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, M.MAVLINK_MSG_ID_MISSION_SET_CURRENT})
    """The messages :meth:`handle` answers."""

    # ----- the public face -----
    def handle(self, msg: M.MAVLink_message, now_s: float) -> list[M.MAVLink_message]:
        """The replies to one mission-protocol message received at sim time ``now_s``."""
        return self._handlers[msg.get_msgId()](msg, (msg.get_srcSystem(), msg.get_srcComponent()), now_s)

    def poll(self, now_s: float) -> list[M.MAVLink_message]:
        """What is due at ``now_s``: a re-request, a timed-out transfer's answer, MISSION_CURRENT."""
        out, self._outbox = self._outbox, []
        facts = self.facts
        if self.state is not State.IDLE and now_s - self._last_recv_s > facts.upload_timeout_s:
            was_upload = self.state is State.UPLOAD
            self.state = State.IDLE
            self._say(facts.timeout_severity, facts.timeout_text)
            if was_upload and facts.timeout_result is not None:
                out.append(self._ack(self._partner, facts.timeout_result, self._type))
        elif self.state is State.UPLOAD and now_s - self._last_request_s >= facts.rerequest_interval_s:
            out.append(self._request(now_s))
        if now_s >= self._next_current_s:
            assert facts.mission_current_interval_s is not None
            self._next_current_s = now_s + facts.mission_current_interval_s
            out.append(self.mission_current())
        self._set_next_poll()
        return out

    def mission_current(self) -> M.MAVLink_message:
        """MISSION_CURRENT now: NO_MISSION without items, NOT_STARTED before the first flight, then
        the flight's state (ACTIVE, PAUSED, COMPLETE)."""
        count = len(self.items[MISSION])
        if self.facts.home_is_item_zero:
            total = max(count - 1, 0)  # ArduPilot counts the items after home
        else:
            total = count if count > 0 else UINT16_MAX
        if count == 0:
            state = M.MISSION_STATE_NO_MISSION
        else:
            state = self.flight_state if self.flight_state is not None else M.MISSION_STATE_NOT_STARTED
        mode = self.flight_mission_mode if self.flight_mission_mode is not None else self.facts.current_mission_mode
        return M.MAVLink_mission_current_message(self.current_seq, total, state, mode)

    # ----- the flight's reports -----
    def item_reached(self, seq: int) -> None:
        """The flight reached item ``seq``: MISSION_ITEM_REACHED goes out at the next :meth:`poll`."""
        self._outbox.append(M.MAVLink_mission_item_reached_message(seq))
        self.next_poll_s = -math.inf

    def set_progress(self, state: int, mission_mode: int | None) -> None:
        """The flight's MISSION_STATE_* and mission_mode now; MISSION_CURRENT goes out when they or
        the current item change, as both firmwares send it on a change."""
        key = (self.current_seq, state, mission_mode)
        if key != self._progress_sent:
            self._progress_sent = key
            self.flight_state, self.flight_mission_mode = state, mission_mode
            self._outbox.append(self.mission_current())
            self.next_poll_s = -math.inf

    # ----- upload -----
    def _on_count(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        facts, mission_type = self.facts, msg.mission_type
        if mission_type not in MISSION_TYPES:
            return [self._ack(partner, facts.unknown_type_result, mission_type)]
        if self.state is State.UPLOAD:
            if partner != self._partner:
                return [self._ack(partner, facts.busy_result, mission_type)]
            if not facts.count_restarts_upload:
                if self._next_seq == 0:  # our request was lost: ask again
                    self._last_recv_s = now_s
                    return [self._request(now_s)]
                self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                return [self._ack(partner, M.MAV_MISSION_ERROR, self._type)]
        elif self.state is State.DOWNLOAD:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: IGN MISSION_COUNT: Busy")
            return [self._ack(partner, facts.busy_result, mission_type)]
        capacity = facts.max_items[mission_type]
        if msg.count > capacity:
            self.state = State.IDLE
            if facts.capacity_text:
                self._say(M.MAV_SEVERITY_WARNING, f"Only {capacity} items are supported")
            return [self._ack(partner, M.MAV_MISSION_NO_SPACE, mission_type)]
        self._type, self._partner, self._count = mission_type, partner, msg.count
        self._next_seq, self._received = 0, []
        self._last_recv_s = now_s
        if not self._atomic():
            del self.items[mission_type][msg.count:]
            self._changed(mission_type)
        if msg.count == 0:
            return [self._complete(partner)]
        self.state = State.UPLOAD
        return [self._request(now_s)]

    def _on_item(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        facts = self.facts
        legacy = msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM
        self._note_kind(legacy, 1)
        if self.state is not State.UPLOAD:
            if facts.stateful_download and self.state is State.DOWNLOAD:
                self._say(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Busy")
                return [self._ack(partner, M.MAV_MISSION_ERROR, msg.mission_type)]
            if partner == self._partner and msg.seq + 1 == self._done_seq and not facts.count_restarts_upload:
                # PX4: the ground station missed our last ACK and sent the last item again.
                return [self._ack(partner, M.MAV_MISSION_ACCEPTED, msg.mission_type)]
            self._say(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
            return [self._ack(partner, M.MAV_MISSION_ERROR, msg.mission_type)]
        if partner != self._partner:
            return [self._ack(partner, facts.busy_result, msg.mission_type)]
        if msg.mission_type != self._type:
            return [self._ack(partner, M.MAV_MISSION_ERROR, msg.mission_type)]
        if msg.seq != self._next_seq:
            self._last_recv_s = now_s
            if facts.wrong_item_result is None:
                return []  # PX4 ignores it and re-requests the one it wants
            return [self._ack(partner, facts.wrong_item_result, self._type)]
        item = MissionItem.from_message(msg)
        problem = self._item_problem(item)
        if problem is not None:
            self.state = State.IDLE
            return [self._ack(partner, problem, self._type)]
        self._store(item)
        self._last_recv_s = now_s
        self._next_seq += 1
        if self._next_seq == self._count:
            self.state = State.IDLE
            return [self._complete(partner)]
        return [self._request(now_s)]

    def _item_problem(self, item: MissionItem) -> int | None:
        """The MAV_MISSION_RESULT refusing ``item`` in the open upload, or None."""
        facts = self.facts
        if item.frame not in facts.frames:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if item.command not in facts.commands[self._type]:
            return M.MAV_MISSION_UNSUPPORTED
        if self._type == MISSION and item.command in facts.refused_in_mission:
            return M.MAV_MISSION_ERROR
        if (not facts.fence_vertex_check_at_end and item.command in POLYGON_VERTEX_COMMANDS
                and round(item.params[0]) < 3):
            return M.MAV_MISSION_ERROR  # PX4: "Fence: too few vertices"
        return None

    def _store(self, item: MissionItem) -> None:
        if self._atomic():
            self._received.append(item)
            return
        items = self.items[self._type]
        if self._next_seq < len(items):
            items[self._next_seq] = item
        else:
            items.append(item)
        self._changed(self._type)

    def _atomic(self) -> bool:
        # ArduPilot's fence is checked as a whole before it is stored; its waypoints are written as they come.
        return self.facts.atomic_upload or (self.facts.fence_vertex_check_at_end and self._type == FENCE)

    def _complete(self, partner: Partner) -> M.MAVLink_message:
        """Store the finished upload and answer it."""
        facts = self.facts
        self.state = State.IDLE
        self._done_seq = self._count
        if self._atomic():
            if self._type == FENCE and facts.fence_vertex_check_at_end and not polygons_complete(self._received):
                self._say(M.MAV_SEVERITY_INFO, "Incorrect item count")
                self._say(M.MAV_SEVERITY_WARNING, "Fence validation failed")
                return self._ack(partner, M.MAV_MISSION_ERROR, self._type)
            self.items[self._type] = self._received
            self._changed(self._type)
        if self._type == MISSION:
            flagged = [seq for seq, item in enumerate(self.items[MISSION]) if item.current]
            self.current_seq = flagged[0] if flagged else 0
            if facts.complete_text is not None:
                self._say(M.MAV_SEVERITY_INFO, facts.complete_text)
        return self._ack(partner, M.MAV_MISSION_ACCEPTED, self._type)

    def _request(self, now_s: float) -> M.MAVLink_message:
        """The request of the item the upload waits for."""
        self._last_request_s = now_s
        self._set_next_poll()
        to, seq = self._partner, self._next_seq
        if self.facts.requests_legacy or not self._int_mode:
            return M.MAVLink_mission_request_message(to[0], to[1], seq, self._type)
        return M.MAVLink_mission_request_int_message(to[0], to[1], seq, self._type)

    # ----- download -----
    def _on_request_list(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        facts, mission_type = self.facts, msg.mission_type
        if mission_type not in MISSION_TYPES:
            return [self._ack(partner, facts.unknown_type_result, mission_type)]
        if self.state is State.UPLOAD and not facts.stateful_download:
            return [self._ack(partner, facts.busy_result, mission_type)]
        if facts.stateful_download:
            if self.state is State.DOWNLOAD and self._next_seq == self._count:
                self.state = State.IDLE  # all sent, the ACK lost: a new download may start
            same = partner == self._partner and mission_type == self._type
            if not (self.state is State.IDLE or (self.state is State.DOWNLOAD and same)):
                self._say(M.MAV_SEVERITY_INFO, "Mission download request ignored, already active")
                return []
            self.state = State.DOWNLOAD
            self._type, self._partner, self._next_seq = mission_type, partner, 0
            self._count = len(self.items[mission_type])
            self._last_recv_s = now_s
            self._set_next_poll()
        return [M.MAVLink_mission_count_message(partner[0], partner[1], len(self.items[mission_type]), mission_type)]

    def _on_request(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        facts = self.facts
        legacy = msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_REQUEST
        self._note_kind(legacy, 0)
        seq, mission_type = msg.seq, msg.mission_type
        if mission_type not in MISSION_TYPES:
            return [self._ack(partner, facts.unknown_type_result, mission_type)]
        if facts.stateful_download:
            return self._stateful_request(seq, mission_type, partner, legacy, now_s)
        if self.state is State.UPLOAD:
            return [self._ack(partner, facts.busy_result, mission_type)]
        items = self.items[mission_type]
        if seq < len(items) or (facts.home_is_item_zero and mission_type == MISSION and seq == 0):
            return [self._item_message(seq, mission_type, partner, legacy)]
        out = []
        if facts.count_before_bad_request:
            out.append(M.MAVLink_mission_count_message(partner[0], partner[1], len(items), mission_type))
        out.append(self._ack(partner, facts.bad_request_result, mission_type))
        return out

    def _stateful_request(self, seq: int, mission_type: int, partner: Partner, legacy: bool,
                          now_s: float) -> list[M.MAVLink_message]:
        """A request in PX4's download transfer: the next item, or the last one again."""
        if self.state is State.IDLE:
            return []  # PX4 ignores it silently: some OSDs send stray requests
        if partner != self._partner:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: partner id mismatch")
            return []
        if self.state is State.UPLOAD:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
            return []
        if mission_type != self._type:
            return []
        self._last_recv_s = now_s
        if seq == self._next_seq and seq < self._count:
            self._next_seq += 1
        elif seq != self._next_seq - 1 or seq >= len(self.items[mission_type]):
            self.state = State.IDLE
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return [self._ack(partner, self.facts.bad_request_result, mission_type)]
        return [self._item_message(seq, mission_type, partner, legacy)]

    def _item_message(self, seq: int, mission_type: int, to: Partner, legacy: bool) -> M.MAVLink_message:
        if self.facts.home_is_item_zero and mission_type == MISSION and seq == 0:
            item = self._home_item
        else:
            item = self.items[mission_type][seq]
        return item.message(seq=seq, mission_type=mission_type, to=to, legacy=legacy,
                            int_frames=self.facts.download_int_frames,
                            current=mission_type == MISSION and seq == self.current_seq)

    def _on_ack(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        # The ground station ends a download (or cancels an upload); an upload's ACK comes from us.
        if partner != self._partner or msg.mission_type != self._type:
            return []
        if self.state is State.DOWNLOAD or (self.state is State.UPLOAD
                                            and msg.type == M.MAV_MISSION_OPERATION_CANCELLED):
            self.state = State.IDLE
        return []

    # ----- clear, current -----
    def _on_clear_all(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        facts, mission_type = self.facts, msg.mission_type
        if mission_type == ALL_TYPES:
            if facts.clear_all_types_result != M.MAV_MISSION_ACCEPTED:
                return [self._ack(partner, facts.clear_all_types_result, mission_type)]
            types: tuple[int, ...] = MISSION_TYPES
        elif mission_type in MISSION_TYPES:
            types = (mission_type,)
        else:
            return [self._ack(partner, facts.unknown_type_result, mission_type)]
        if self.state is not State.IDLE:
            if facts.stateful_download:
                self._say(M.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
                return []
            if partner != self._partner:
                return [self._ack(partner, facts.busy_result, mission_type)]
            self.state = State.IDLE  # ArduPilot: the uploader's clear cancels its upload
        for t in types:
            self.items[t] = []
            self._changed(t)
        if MISSION in types:
            self.current_seq = 0
        return [self._ack(partner, M.MAV_MISSION_ACCEPTED, mission_type)]

    def _on_set_current(self, msg: M.MAVLink_message, partner: Partner, now_s: float) -> list[M.MAVLink_message]:
        if self.state is not State.IDLE and self.facts.stateful_download:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: IGN WP CURR CMD: Busy")
            return []
        if msg.seq >= len(self.items[MISSION]):
            if self.facts.stateful_download:
                self._say(M.MAV_SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list")
            return []  # ArduPilot leaves it unanswered (4.7-dev SITL)
        self.current_seq = msg.seq
        return [self.mission_current()]

    # ----- helpers -----
    def _changed(self, mission_type: int) -> None:
        """Items of ``mission_type`` were stored or cleared: a new mission is not yet flown."""
        self.revision += 1
        if mission_type == MISSION:
            self.flight_state, self.flight_mission_mode = None, None

    def _ack(self, to: Partner, result: int, mission_type: int) -> M.MAVLink_message:
        return M.MAVLink_mission_ack_message(to[0], to[1], result, mission_type)

    def _note_kind(self, legacy: bool, which: int) -> None:
        """Remember the message kind the ground station speaks; say the family's warning once."""
        self._int_mode = not legacy
        warnings = self.facts.legacy_warning
        if legacy and warnings is not None and warnings[which] not in self._warned:
            self._warned.add(warnings[which])
            self._say(M.MAV_SEVERITY_WARNING, warnings[which])

    def _set_next_poll(self) -> None:
        if self.state is State.UPLOAD:
            due = min(self._last_request_s + self.facts.rerequest_interval_s,
                      self._last_recv_s + self.facts.upload_timeout_s)
        elif self.state is State.DOWNLOAD:
            due = self._last_recv_s + self.facts.upload_timeout_s
        else:
            due = math.inf
        self.next_poll_s = min(due, self._next_current_s)


def polygons_complete(items: list[MissionItem]) -> bool:
    """Whether every polygon in a fence upload has the vertices its first vertex's param1 counts
    (ArduPilot's AC_PolyFence_loader check); circles and the return point stand alone."""
    seq = 0
    while seq < len(items):
        item = items[seq]
        if item.command in POLYGON_VERTEX_COMMANDS:
            count = round(item.params[0]) if math.isfinite(item.params[0]) else 0
            group = items[seq:seq + count]
            if count < 3 or len(group) < count or any(i.command != item.command for i in group):
                return False
            seq += count
        else:
            seq += 1
    return True
