"""The ground station's batch decoder (``gcs run --codec batch``): every link's LOCAL_POSITION_NED and
ATTITUDE, a fleet's reports of one pass of the event loop decoded in one
:func:`protocol.batch_codec.unpack_frames` call per message type instead of one pymavlink decode each.

Each link hands those frames raw (:meth:`protocol.link.Link.take_raw`: counted, tapped and bound to
their sender as if decoded); they wait here, and so does every decoded message that arrives while
any wait (:meth:`RawTelemetry.defer`), until :meth:`RawTelemetry.flush`: at the end of the event
loop's pass, or when the formation samples the fleet. The flush hands each vehicle its reports as
fields (:meth:`gcs.flight.vehicle.Vehicle.receive_local_position`, ``receive_attitude``) and the
decoded messages as ever, all in arrival order, so each vehicle's state after a flush is the one
the per-message path gives (and ``gcs replay`` of the flight's ``.tlog`` gives). A frame the batch
decoder does not take, or of a system that is no vehicle on its link, is decoded by pymavlink and
routed as any other message. What the vehicles send while a flush hands them their reports (the
setpoints a climb streams on each position report) leaves packed several to a datagram on the
links in :attr:`RawTelemetry.packed_links`, as a formation tick's setpoints do.
"""
from __future__ import annotations

import asyncio
import functools
import time
from typing import TYPE_CHECKING

from protocol.batch_codec import unpack_frames
from protocol.dialect import mavlink
from protocol.link import Message, UdpLink

if TYPE_CHECKING:
    from gcs.flight.link_router import LinkRouter

_POSITION = mavlink.MAVLink_local_position_ned_message
_ATTITUDE = mavlink.MAVLink_attitude_message
RAW_MESSAGE_IDS = (_POSITION.id, _ATTITUDE.id)
"""The messages taken raw: a fleet's telemetry at 20 Hz and 5 Hz per vehicle."""
_POSITION_ID, _ATTITUDE_ID = RAW_MESSAGE_IDS
# The fields the vehicles take, by their place in fieldnames (what unpack_frames' columns follow).
_P = {name: _POSITION.fieldnames.index(name) for name in ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz")}
_A = {name: _ATTITUDE.fieldnames.index(name) for name in ("time_boot_ms", "roll", "pitch")}


class RawTelemetry:
    """The raw frames of a fleet's links and the decoded messages behind them, in arrival order,
    until :meth:`flush`. Create it in the running event loop; :meth:`attach` each link's router."""

    def __init__(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._pending: list[tuple[LinkRouter, bytes | Message]] = []
        self._scheduled = False
        self.packed_links: list[UdpLink] = []  # links of several vehicles: what a flush makes them send leaves packed

    def attach(self, router: LinkRouter) -> bool:
        """Take ``router``'s link's LOCAL_POSITION_NED and ATTITUDE raw; False (and nothing changed)
        if the link cannot hand frames raw (signing, TCP)."""
        assert router.link is not None
        if not router.link.take_raw(RAW_MESSAGE_IDS, functools.partial(self._take, router)):
            return False
        router.raw = self
        return True

    def _take(self, router: LinkRouter, frames: list[bytes], _origin: object) -> None:
        self._pending += [(router, frame) for frame in frames]
        if not self._scheduled:
            self._scheduled = True
            self._loop.call_soon(self.flush)

    def defer(self, router: LinkRouter, msg: Message) -> bool:
        """Keep ``msg`` (decoded on ``router``'s link) behind the frames that wait, if any; False if none wait."""
        if not self._pending:
            return False
        self._pending.append((router, msg))
        return True

    def flush(self) -> None:
        """Decode every waiting frame (one batch per message type) and hand everything that waits to
        its vehicle, in arrival order."""
        self._scheduled = False
        items, self._pending = self._pending, []
        if not items:
            return
        for link in self.packed_links:
            link.cork()
        try:
            self._hand_over(items)
        finally:
            for link in self.packed_links:
                link.uncork()

    def _hand_over(self, items: list[tuple[LinkRouter, bytes | Message]]) -> None:
        positions = [p for _, p in items if p.__class__ is bytes and p[7] == _POSITION_ID]
        attitudes = [p for _, p in items if p.__class__ is bytes and p[7] != _POSITION_ID]
        pos = unpack_frames(_POSITION, positions)
        att = unpack_frames(_ATTITUDE, attitudes)
        pos_rows, pos_ok = pos.fields.tolist(), pos.valid.tolist()
        pos_sys, pos_comp = pos.src_system.tolist(), pos.src_component.tolist()
        att_rows, att_ok = att.fields.tolist(), att.valid.tolist()
        att_sys, att_comp = att.src_system.tolist(), att.src_component.tolist()
        t, x, y, z, vx, vy, vz = _P.values()
        at, roll, pitch = _A.values()
        wall_s = time.monotonic()  # one arrival time for the pass: what the vehicles' wall clocks need
        k_pos = k_att = 0
        for router, item in items:
            if item.__class__ is not bytes:
                router.deliver(item)  # type: ignore[arg-type]
                continue
            frame: bytes = item  # type: ignore[assignment]
            if frame[7] == _POSITION_ID:
                k, k_pos = k_pos, k_pos + 1
                vehicle = router.vehicles.get(pos_sys[k]) if pos_ok[k] else None
                if vehicle is not None:
                    r = pos_rows[k]
                    vehicle.receive_local_position(pos_comp[k], int(r[t]), (r[x], r[y], r[z]), (r[vx], r[vy], r[vz]),
                                                   wall_s)
                    continue
            else:
                k, k_att = k_att, k_att + 1
                vehicle = router.vehicles.get(att_sys[k]) if att_ok[k] else None
                if vehicle is not None:
                    r = att_rows[k]
                    vehicle.receive_attitude(att_comp[k], int(r[at]), r[roll], r[pitch], wall_s)
                    continue
            assert router.link is not None
            msg = router.link.decode_raw(frame)  # not the batch decoder's, or no vehicle's: as ever
            if msg is not None:
                router.deliver(msg)
