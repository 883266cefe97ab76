"""Every vehicle of a network on one UDP port (``sitl-fleet --shared-port P``), as a router serves them.

One ``udpin`` socket carries the MAVLink traffic of many vehicles, the way mavlink-router,
MAVProxy or a telemetry radio hands a ground station a whole fleet: each vehicle packs with
its own system id and sequence numbers (a :class:`PortVoice` stands where a vehicle endpoint
expects its link), and what arrives is routed by ``target_system``: to that vehicle, or to
every vehicle for a broadcast (target 0, or a message with no target, such as the ground
station's HEARTBEAT). A ground station that sends one HEARTBEAT per vehicle per second
would hand every vehicle N of them a second; a broadcast from the same sender is delivered
to all at most once per :data:`BROADCAST_REPEAT_S` of sim time, far below every GCS
failsafe timeout (ArduCopter FS_GCS_TIMEOUT 5 s, PX4 COM_DL_LOSS_T 10 s).

Sending: the fleet corks the port for a tick's telemetry (:meth:`protocol.link.UdpLink.cork`),
so the tick's frames leave packed several to a datagram, one system call for many vehicles.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from protocol.dialect import mavlink
from protocol.link import SHARED_RECEIVE_BUFFER_BYTES, Address, Message, UdpLink, open_link
from protocol.link_stats import LinkStats
from protocol.signing import SigningConfig, SigningMAVLink

BROADCAST_REPEAT_S = 0.25  # sim time: a broadcast from one sender reaches every vehicle at most this often


class PortVoice:
    """One vehicle on a :class:`SharedPort`: its own ids and sequence numbers, the port's socket."""

    def __init__(self, port: SharedPort, system_id: int) -> None:
        self.port = port
        link = port.link
        self.mav = SigningMAVLink(None, srcSystem=system_id, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.mav.signing = link.mav.signing  # the port's key and replay windows
        self.name = f"vehicle {system_id} on {link.name}"

    def __repr__(self) -> str:
        return f"<PortVoice {self.name}>"

    @property
    def stats(self) -> LinkStats:
        """The port's counters (shared by its vehicles)."""
        return self.port.link.stats

    @property
    def local_address(self) -> Address:
        return self.port.link.local_address

    def send(self, msg: Message) -> None:
        """Pack ``msg`` with this vehicle's ids and next sequence number; send it on the port."""
        mav = self.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        self.port.link.send_bytes(buf)

    def send_bytes(self, buf: bytes) -> None:
        """Send an already packed frame on the port."""
        self.port.link.send_bytes(buf)


class SharedPort:
    """The vehicles of one network behind one UDP link; routes what it receives to them.

    Open it with :meth:`open`. Attributes: ``link`` (the ``udpin`` link), ``system_ids`` and
    ``voices`` (one :class:`PortVoice` per vehicle, in the order of ``system_ids``).
    """

    def __init__(self, system_ids: Sequence[int], *, deliver: Callable[[int, Message], None],
                 clock: Callable[[], float]) -> None:
        if len(set(system_ids)) != len(system_ids):
            raise ValueError(f"the vehicles of one port need distinct system ids, got {list(system_ids)}")
        self.system_ids = tuple(system_ids)
        self._index = {sysid: i for i, sysid in enumerate(system_ids)}
        self._deliver = deliver
        self._clock = clock
        self._last_heartbeat_s: dict[tuple[int, int], float] = {}  # sender -> sim time it was last broadcast
        self.link: UdpLink
        self.voices: list[PortVoice] = []

    @classmethod
    async def open(cls, url: str, system_ids: Sequence[int], *, deliver: Callable[[int, Message], None],
                   clock: Callable[[], float], signing: SigningConfig | None = None) -> SharedPort:
        """Bind ``url`` (``udpin:HOST:PORT``) for the vehicles ``system_ids``; ``deliver(index, msg)`` hands
        a received message to the vehicle at ``index``, ``clock`` is sim time. LinkOpenError if it cannot bind."""
        port = cls(system_ids, deliver=deliver, clock=clock)
        link = await open_link(url, source_system=system_ids[0], source_component=mavlink.MAV_COMP_ID_AUTOPILOT1,
                               on_message=port.on_message, name=f"shared port {url}", signing=signing,
                               receive_buffer_bytes=SHARED_RECEIVE_BUFFER_BYTES)
        assert isinstance(link, UdpLink)
        port.link = link
        port.voices = [PortVoice(port, sysid) for sysid in system_ids]
        return port

    def on_message(self, msg: Message) -> None:
        """Route one received message: to its target vehicle, or to every vehicle for a broadcast."""
        target = getattr(msg, "target_system", 0)
        if target:
            index = self._index.get(target)
            if index is not None:
                self._deliver(index, msg)
            return
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            key = (msg.get_srcSystem(), msg.get_srcComponent())
            now = self._clock()
            last = self._last_heartbeat_s.get(key)
            if last is not None and 0.0 <= now - last < BROADCAST_REPEAT_S:
                return
            self._last_heartbeat_s[key] = now
        for index in range(len(self.system_ids)):
            self._deliver(index, msg)
