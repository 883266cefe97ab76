"""Stream scheduling: which telemetry message is due when, on the sim clock.

A vehicle streams each message at its own interval: the family's defaults
(:attr:`protocol.autopilot_family.AutopilotFamily.default_intervals_s`, or the fleet's
``--stream`` rates), changed by MAV_CMD_SET_MESSAGE_INTERVAL or, on a family with stream
groups (ArduPilot), by REQUEST_DATA_STREAM through the SRn_* parameters. A stream keeps its
phase on the sim clock whenever it was asked for, so every vehicle reports at the same
instants and a ground station ticking on one vehicle's reports finds every other vehicle's
report of the same time.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from protocol.ardupilot import MAX_STREAM_RATE_HZ
from protocol.autopilot_family import StreamGroup
from protocol.dialect import mavlink as M
from sitl_sim.autopilot import ACCEPTED, DENIED
from sitl_sim.param_table import ParameterTable
from sitl_sim.telemetry import MessageBuilder, PhysicalState

DUE_TOLERANCE_S = 1e-6
MIN_INTERVAL_S = 0.001
# The order of a tick's messages: the HEARTBEAT first (a ground station learns who speaks from it
# and drops what comes before), then the position reports, since an asyncio ground station (ours)
# reads one datagram per socket per pass of its event loop: a report queued behind an ATTITUDE
# would reach its control tick late. Ranks up to REPORT_RANK are what ``send_due(reports_only=True)``
# sends, so that the fleet can send every vehicle's reports before anyone's other streams.
_SEND_RANK = {M.MAVLINK_MSG_ID_HEARTBEAT: 0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1,
              M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1}
REPORT_RANK = 1


def aligned_due(now_s: float, interval_s: float) -> float:
    """The first multiple of ``interval_s`` of sim time at or after ``now_s``."""
    return math.ceil(now_s / interval_s - DUE_TOLERANCE_S) * interval_s


class StreamSchedule:
    """One vehicle's message rates and when each stream is next due.

    Args:
        defaults_s: message id -> interval streamed unasked, s (also what an interval of 0 restores).
        builders: the vehicle's message builders (:attr:`sitl_sim.telemetry.VehicleTelemetry.builders`).
        clock: sim time now, s.
        say: tells the ground station why a request was denied (a STATUSTEXT warning).
        stream_groups: the family's REQUEST_DATA_STREAM groups.
    """

    def __init__(self, *, defaults_s: Mapping[int, float], builders: Mapping[int, MessageBuilder],
                 clock: Callable[[], float],
                 say: Callable[[str], None], stream_groups: tuple[StreamGroup, ...]) -> None:
        self._defaults = dict(defaults_s)
        self._builders = builders
        self._clock = clock
        self._say = say
        self._stream_groups = stream_groups
        self.intervals_s: dict[int, float] = dict(defaults_s)
        self._next_due_s: dict[int, float] = {msg_id: 0.0 for msg_id in self.intervals_s}
        # Where next_due_s lives: a cell of its own, or the vehicle's cell of the fleet's array (bind_next_due).
        self._due_cells = np.zeros(1)
        self._due_cell = 0
        self._stream_order: list[tuple[int, float, int]] | None = None  # (id, interval, rank) in rank order
        self.position_report_s: float | None = None
        """Sim time of the last LOCAL_POSITION_NED/GLOBAL_POSITION_INT sent."""

    @property
    def next_due_s(self) -> float:
        """When the earliest stream is due, s of sim time (-inf after a rate change: now)."""
        return self._due_cells[self._due_cell]

    @next_due_s.setter
    def next_due_s(self, due_s: float) -> None:
        self._due_cells[self._due_cell] = due_s

    def bind_next_due(self, cells: np.ndarray, index: int) -> None:
        """Keep :attr:`next_due_s` in ``cells[index]`` from now on (float64), so that a fleet sees in one array
        operation which of its vehicles have a stream due (:meth:`sitl_sim.fleet.SitlFleet.tick`)."""
        cells[index] = self.next_due_s
        self._due_cells, self._due_cell = cells, index

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``msg_id`` every ``interval_us`` µs (< 0: stop,
        0: the default); returns the MAV_RESULT."""
        if (msg_id not in self._builders or msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                or not math.isfinite(interval_us)):
            self._say(f"Message interval denied for id {msg_id}")
            return DENIED
        if interval_us < 0:
            self.intervals_s.pop(msg_id, None)
        elif interval_us == 0:
            default = self._defaults.get(msg_id)
            if default is None:
                self.intervals_s.pop(msg_id, None)
            else:
                self.intervals_s[msg_id] = default
        else:
            self.intervals_s[msg_id] = max(interval_us * 1e-6, MIN_INTERVAL_S)
        if msg_id in self.intervals_s:
            self._next_due_s[msg_id] = aligned_due(self._clock(), self.intervals_s[msg_id])
        self._rates_changed()
        return ACCEPTED

    def set_group_rate_from_param(self, name: str, value_hz: float) -> None:
        """Parameter-change listener: an SRn_* parameter sets the rate of its stream group, Hz."""
        for group in self._stream_groups:
            if group.rate_param == name:
                self._set_group_rate(group.message_ids, value_hz)

    def request_data_stream(self, msg: M.MAVLink_message, params: ParameterTable) -> None:
        """REQUEST_DATA_STREAM: set the SRn_* parameter of each group asked for (which sets its rate).
        A family without stream groups (PX4) ignores it."""
        rate = min(float(msg.req_message_rate), MAX_STREAM_RATE_HZ) if msg.start_stop else 0.0
        for group in self._stream_groups:
            if msg.req_stream_id in (M.MAV_DATA_STREAM_ALL, group.stream_id):
                params.set(group.rate_param, rate)

    def _set_group_rate(self, msg_ids: tuple[int, ...], rate_hz: float) -> None:
        now = self._clock()
        for msg_id in msg_ids:
            if rate_hz > 0:
                self.intervals_s[msg_id] = 1.0 / rate_hz
                self._next_due_s[msg_id] = aligned_due(now, 1.0 / rate_hz)
            else:
                self.intervals_s.pop(msg_id, None)
        self._rates_changed()

    def _rates_changed(self) -> None:
        self.next_due_s = -math.inf
        self._stream_order = None

    def send_due(self, now_s: float, state: PhysicalState, send: Callable[[M.MAVLink_message], None],
                 reports_only: bool = False, defer: Mapping[int, Callable[[float], bool]] | None = None) -> None:
        """Build and ``send`` every stream whose interval has elapsed at ``now_s``; with
        ``reports_only``, only the HEARTBEAT and the position reports (a later call sends the rest).

        ``defer``: message id -> a function that, instead of the builder and ``send``, gives the
        message its turn to be packed later with the whole fleet's (:class:`sitl_sim.frame_batch.FrameBatch`)
        and returns whether the vehicle has one (False: none yet, as a builder's None)."""
        # Sim time is a sum of physics steps: a stream due on a tick may read a rounding error late.
        if now_s < self.next_due_s - DUE_TOLERANCE_S:
            return  # nothing due (at 40 Hz and 20 Hz streams, every other tick)
        next_due = self._next_due_s
        builders = self._builders
        earliest = math.inf
        order = self._stream_order
        if order is None:
            ranked = ((msg_id, interval, _SEND_RANK.get(msg_id, REPORT_RANK + 1))
                      for msg_id, interval in self.intervals_s.items())
            order = self._stream_order = sorted(ranked, key=lambda stream: stream[2])
        for msg_id, interval, rank in order:
            due = next_due.get(msg_id, 0.0)
            if reports_only and rank > REPORT_RANK:
                if now_s >= due - DUE_TOLERANCE_S:
                    return  # the rest is still due, so next_due_s lets the full call through
                # Not due: the full call would only have taken its due time into next_due_s.
                earliest = min(earliest, due)
                continue
            if now_s >= due - DUE_TOLERANCE_S:
                reserve = defer.get(msg_id) if defer is not None else None
                if reserve is not None:
                    sent = reserve(now_s)
                else:
                    msg = builders[msg_id](now_s, state)
                    sent = msg is not None  # None: the vehicle has none yet (sitl_sim.boot)
                    if sent:
                        send(msg)
                # Next due one interval on, keeping the phase; if that is already past (an interval shorter
                # than the tick, or a late tick), the next tick, never again in this one.
                due = next_due[msg_id] = max(due + interval, now_s + DUE_TOLERANCE_S)
                if sent and rank == REPORT_RANK:  # LOCAL_POSITION_NED, GLOBAL_POSITION_INT
                    self.position_report_s = now_s
            if due < earliest:
                earliest = due
        self.next_due_s = earliest
