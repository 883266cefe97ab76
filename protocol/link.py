"""Asyncio MAVLink endpoints over UDP and TCP, with pymavlink's codec and nothing else.

Open one with a pymavlink-style connection string (see :mod:`protocol.connection`)::

    link = await open_link("udpin:0.0.0.0:14550", source_system=1, source_component=1,
                           on_message=handle)
    ack = link.wait_for(is_my_ack, timeout_s=1.0)   # registered now, before the request
    link.send(command)                              # packs MAVLink 2 and sends; never blocks
    reply = await ack                               # LinkTimeout if nothing matched in time
    with link.subscribe(is_param_value) as values:  # a stream of replies, queued from now on
        link.send(request)
        first = await values.get(timeout_s=0.5)
    await link.aclose()                             # or ``async with await open_link(...)``

Kinds of link:

- ``udpin``: binds HOST:PORT; every address that sends it a valid packet becomes a peer, and
  :meth:`Link.send` goes to every peer plus the fixed destinations added with
  :meth:`Link.add_destination` (how the SITL serves ``--out udp:127.0.0.1:14550``).
- ``udpout``: sends to HOST:PORT from an ephemeral port and receives the replies. Its socket
  is connected, so the kernel discards every datagram from any other address before the link
  sees it (a flood of them costs the link nothing, and is not counted: Linux counts it in
  ``/proc/net/snmp``, Udp NoPorts). A peer that answers from another port than the one it
  is sent to is not heard at all; ArduPilot and PX4 answer from the port they listen on.
- ``tcp``: a client, parsing the byte stream.  ``tcpin``: a server, any number of clients,
  each with its own parser; sends go to all of them.

Source binding (``bind_sources=True``, what the ground station opens): on a ``udpin`` link
each sender ``(system id, component id)`` is bound to the address it was first heard from,
on a ``tcpin`` link to its connection (until it closes); a frame claiming the same ids from anywhere else is
dropped before anyone sees it (not delivered, tapped or learnt as a peer) and counted in
``stats.foreign_drops``, with a warning at most every :data:`DROP_REPORT_INTERVAL_S`;
:attr:`Link.foreign_sources` keeps the first other address (or connection) each bound id was
claimed from, so that a ground station can name both senders of a duplicate system id.
Without it (the SITL's links) a link answers whoever sends, as ArduPilot and PX4 do on an
unsigned link. Only signing stops a sender that uses the bound address itself.

Receiving: each decoded message goes first to ``on_message`` and then to the registered
waiters and subscriptions. Exceptions from ``on_message`` are logged and counted in
``stats.callback_errors``; the reader carries on. Garbage, bad CRCs, unknown message ids and
truncated frames are counted in ``stats.parse_errors`` and never delivered. MAVLink 1 frames
are accepted. A UDP datagram is parsed on its own: a frame cut at the end of a datagram is
dropped rather than glued to the next datagram. A datagram may hold several frames, as a
router or ``sitl-fleet --shared-port`` packs them; whole MAVLink 2 frames are split by their
headers and decoded one by one without the byte-wise parser.

Packing (UDP): between :meth:`UdpLink.cork` and :meth:`UdpLink.uncork` the frames sent are
held and then sent packed several to a datagram of at most :data:`MAX_DATAGRAM_BYTES` (one
system call for many frames: how one port serves a whole fleet). ``stats.tx_packets`` counts
frames either way.

Sending never raises on a socket error and never blocks: errors, and frames dropped while
asyncio has paused writing (its buffer in front of a full socket is above the high-water
mark, 64 KiB by default), are counted in ``stats.send_errors``. Sending on a link closed
with :meth:`Link.close` raises :class:`LinkClosed`.

Raw frames: :meth:`Link.take_raw` makes a UDP link hand the unsigned MAVLink 2 frames of chosen
message ids to a receiver as bytes, undecoded (a ground station decodes a tick's LOCAL_POSITION_NED
of a whole fleet in one :func:`protocol.batch_codec.unpack_frames` pass). Everything else about
such a frame is as if it had been decoded: the link checks its CRC (a bad one is decoded and
counted as today), binds and drops by source, counts it in ``stats`` from its header in arrival
order, taps it and learns its peer. Only ``on_message``, the waiters and the subscriptions do not
see it. Signed frames, signing links, frames the byte-wise parser reads (a datagram that is not
whole MAVLink 2 frames only) and TCP links keep the decoded path.

Tapping: ``packet_tap`` (an argument of :func:`open_link`, or the attribute of that name),
if set, is called as ``packet_tap("rx" | "tx", frame)`` with the bytes of every frame the
link decodes (before ``on_message`` sees it) or sends (once per send, whatever the number of
destinations); a ``.tlog`` recorder is one. Unset, it costs one attribute test per send and
per datagram.

Impairment: :meth:`UdpLink.impair` passes every received datagram and every sent frame
through a seeded :class:`~protocol.impairment.Impairment` (loss, latency ± jitter,
duplication, reordering), what ``sitl-fleet --loss ...`` uses. A TCP stream is reliable and
ordered, so it is never impaired.

Signing (MAVLink 2, :mod:`protocol.signing`): with ``signing`` (a
:class:`~protocol.signing.SigningConfig`) the link signs every frame it packs and drops
every received frame that is unsigned, signed with another key or replayed (a timestamp not
newer than the last of its stream), except the message ids the config allows unsigned.
Those drops are counted in ``stats.signing_rejects``, not in ``stats.parse_errors``, and
never delivered, tapped or learnt as peers, on the UDP fast path as in the byte-wise parser
(pymavlink's ``decode`` checks the signature in both). ``link.mav`` is the codec that packs
for this link, a :class:`~protocol.signing.SigningMAVLink`; every parser shares its
``signing`` state (key, timestamps, replay windows). Without a key it is pymavlink's codec.
"""
from __future__ import annotations

import abc
import asyncio
import collections
import functools
import ipaddress
import itertools
import logging
import socket
import time
from collections.abc import Callable, Iterable
from typing import Any, Literal, TypeAlias, cast

from protocol.connection import ConnectionSpec, parse_connection
from protocol.dialect import mavlink
from protocol.impairment import Impairment, ImpairmentConfig
from protocol.link_stats import DropReport, LinkStats
from protocol.signing import SIGNATURE_REJECTED, SigningConfig, SigningMAVLink

logger = logging.getLogger(__name__)

Message: TypeAlias = mavlink.MAVLink_message
Predicate: TypeAlias = Callable[[Message], bool]
Address: TypeAlias = tuple[str, int]
Direction: TypeAlias = Literal["rx", "tx"]
PacketTap: TypeAlias = Callable[[Direction, bytes], None]
RawReceiver: TypeAlias = Callable[[list[bytes], object], None]
"""Takes the raw frames of one datagram, in arrival order, and their origin (the sender's address)."""

DROP_REPORT_INTERVAL_S = 5.0  # at most one warning per link this often about frames from foreign sources

# A packed datagram stays within one Ethernet frame (1500 - 20 IP - 8 UDP): a radio, a router or
# an autopilot's receive buffer (PX4 reads 1600 bytes at a time) takes it whole.
MAX_DATAGRAM_BYTES = 1472
# A socket that carries a fleet takes a burst of every vehicle's replies at once (a start-up's
# commands to 150 vehicles): the default buffer (212 KiB, a few hundred small datagrams) overflows
# and the kernel drops them (Udp RcvbufErrors). Asked for with ``receive_buffer_bytes`` or
# UdpLink.carry_fleet; the kernel caps it at net.core.rmem_max.
SHARED_RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
# asyncio reads one datagram per socket per pass of its loop: a socket that carries a fleet (opened
# with receive_buffer_bytes) is drained of up to this many more at each wake-up, or a busy loop (a
# sitl-fleet that runs behind) would read the datagrams of a whole fleet at the pace of one vehicle.
DRAIN_MAX_DATAGRAMS = 256
_MAX_UDP_BYTES = 65535
FOREIGN_SOURCES_KEPT = 1024  # at most this many (sysid, compid) keys are remembered in Link.foreign_sources

_PARSER_RESET_LENGTH = mavlink.HEADER_LEN_V1 + 2
_V2_OVERHEAD = mavlink.HEADER_LEN_V2 + 2  # header and CRC around the payload


def _v2_frame_length(data: bytes, start: int) -> int:
    """The length of the MAVLink 2 frame at ``data[start:]`` by its header (length, signature flag),
    or 0 where no whole one starts there."""
    if len(data) - start < _V2_OVERHEAD or data[start] != mavlink.PROTOCOL_MARKER_V2:
        return 0
    flags = data[start + 2]
    if flags & ~mavlink.MAVLINK_IFLAG_SIGNED:
        return 0  # unknown incompatibility flags: the parser reports them
    signature = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if flags & mavlink.MAVLINK_IFLAG_SIGNED else 0
    length = data[start + 1] + _V2_OVERHEAD + signature
    return length if start + length <= len(data) else 0


def _crc_matches(frame: bytes, crc_extra: bytes) -> bool:
    """Whether the CRC of the MAVLink 2 frame ``frame`` (unsigned, whole) is right for a message with
    ``crc_extra``, by pymavlink's CRC (the check its ``decode`` makes)."""
    return mavlink.x25crc(frame[1:-2] + crc_extra).crc == frame[-2] | frame[-1] << 8


def _split_v2_frames(data: bytes) -> list[bytes] | None:
    """The MAVLink 2 frames ``data`` consists of, by their headers; None unless it is whole frames only."""
    frames = []
    start = 0
    while start < len(data):
        length = _v2_frame_length(data, start)
        if not length:
            return None
        frames.append(data[start:start + length] if start or length != len(data) else data)
        start += length
    return frames or None


class LinkError(Exception):
    """Base class of the errors of this module."""


class LinkOpenError(LinkError):
    """The link could not bind, connect or resolve its address."""


class LinkClosed(LinkError):
    """The link was closed while a send, a waiter or a subscription needed it."""


class LinkTimeout(LinkError, asyncio.TimeoutError):
    """No matching message arrived in time (also an ``asyncio.TimeoutError``)."""


class _Waiter:
    """One-shot matcher behind :meth:`Link.wait_for`."""

    __slots__ = ("future", "predicate")

    def __init__(self, predicate: Predicate, future: asyncio.Future[Message]) -> None:
        self.predicate = predicate
        self.future = future

    def offer(self, msg: Message) -> None:
        if self.future.done():
            return
        try:
            matched = self.predicate(msg)
        except Exception as exc:  # the waiting caller gets the predicate's error
            self.future.set_exception(exc)
            return
        if matched:
            self.future.set_result(msg)

    def fail(self, exc: BaseException) -> None:
        if not self.future.done():
            self.future.set_exception(exc)


class Subscription:
    """Messages matching a predicate, queued from creation until :meth:`close`.

    Use it where several replies are expected (parameter lists, progress ACKs): nothing
    that arrives between two :meth:`get` calls is lost. Works as a context manager.
    """

    def __init__(self, link: Link, key: int, predicate: Predicate) -> None:
        self._link = link
        self._key = key
        self._predicate = predicate
        self._items: collections.deque[Message] = collections.deque()
        self._wakeup: asyncio.Future[None] | None = None
        self._error: BaseException | None = None

    def offer(self, msg: Message) -> None:
        """Queue ``msg`` if it matches (called by the link)."""
        try:
            matched = self._predicate(msg)
        except Exception as exc:
            self.fail(exc)
            return
        if matched:
            self._items.append(msg)
            self._wake()

    def fail(self, exc: BaseException) -> None:
        """Make the next :meth:`get` on an empty queue raise ``exc``."""
        self._error = exc
        self._wake()

    def _wake(self) -> None:
        if self._wakeup is not None and not self._wakeup.done():
            self._wakeup.set_result(None)

    async def get(self, timeout_s: float) -> Message:
        """The next queued message; LinkTimeout if none arrives within ``timeout_s``."""
        try:
            async with asyncio.timeout(timeout_s):
                while not self._items:
                    if self._error is not None:
                        raise self._error
                    self._wakeup = asyncio.get_running_loop().create_future()
                    try:
                        await self._wakeup
                    finally:
                        self._wakeup = None
        except TimeoutError:
            raise LinkTimeout(f"link {self._link.name}: nothing matched within {timeout_s:g} s") from None
        return self._items.popleft()

    def close(self) -> None:
        """Stop collecting; queued messages stay readable."""
        self._link._matchers.pop(self._key, None)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class Link(abc.ABC):
    """A MAVLink endpoint; create it with :func:`open_link`."""

    def __init__(
        self,
        spec: ConnectionSpec,
        *,
        source_system: int,
        source_component: int,
        on_message: Callable[[Message], None] | None,
        clock: Callable[[], float],
        name: str,
        packet_tap: PacketTap | None = None,
        signing: SigningConfig | None = None,
        bind_sources: bool = False,
    ) -> None:
        if not 1 <= source_system <= 255:
            raise ValueError(f"source_system must be 1..255, got {source_system}")
        if not 0 <= source_component <= 255:
            raise ValueError(f"source_component must be 0..255, got {source_component}")
        self.spec = spec
        self.name = name
        self.mav = SigningMAVLink(None, srcSystem=source_system, srcComponent=source_component)
        if signing is not None:
            signing.apply(self.mav)  # before any parser exists: they all share this state
        self.stats = LinkStats(clock)
        self.packet_tap = packet_tap
        self._on_message = on_message
        self._bind_sources = bind_sources
        self._bound: dict[tuple[int, int], object] = {}  # (sysid, compid) -> the address or connection it is bound to
        self.foreign_sources: dict[tuple[int, int], object] = {}  # bound (sysid, compid) -> first other origin claiming it
        self._foreign_report = DropReport(f"link {name}: dropped {{count}} frames from a sender using a bound "
                                          "(system, component) id from another address{since}",
                                          interval_s=DROP_REPORT_INTERVAL_S, log=logger)
        self._matchers: dict[int, _Waiter | Subscription] = {}
        self._keys = itertools.count()
        self._raw_crc_extra: dict[int, bytes] = {}  # message id -> its CRC_EXTRA byte, for the ids taken raw
        self._raw_receiver: RawReceiver | None = None
        self._closed = False
        self._closed_future: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r} {self.spec}>"

    @property
    def source_system(self) -> int:
        return self.mav.srcSystem

    @property
    def source_component(self) -> int:
        return self.mav.srcComponent

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    @abc.abstractmethod
    def local_address(self) -> Address:
        """The bound ``(host, port)``: read it back after binding port 0."""

    @property
    @abc.abstractmethod
    def peers(self) -> tuple[Address, ...]:
        """Remote addresses this link currently sends to (besides fixed destinations)."""

    @abc.abstractmethod
    async def _open(self) -> None:
        """Bind or connect; raise LinkOpenError on failure."""

    def add_destination(self, host: str, port: int) -> None:
        """Also send every frame to ``host:port`` (UDP links only; ``host`` an IP literal)."""
        raise LinkError(f"link {self.name}: add_destination needs a udpin or udpout link")

    def send(self, msg: Message) -> None:
        """Pack ``msg`` as MAVLink 2 with this link's ids and next sequence number, and send."""
        if self._closed:
            raise LinkClosed(f"link {self.name} is closed")
        mav = self.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        if self.packet_tap is not None:
            self.packet_tap("tx", buf)
        self._write(buf)

    def send_bytes(self, buf: bytes) -> None:
        """Send an already packed buffer (one frame, for the tap) as it is."""
        if self._closed:
            raise LinkClosed(f"link {self.name} is closed")
        if self.packet_tap is not None:
            self.packet_tap("tx", buf)
        self._write(buf)

    @abc.abstractmethod
    def _write(self, buf: bytes) -> None:
        """Hand ``buf`` to every destination, counting tx and send errors."""

    def _socket_error(self, exc: Exception) -> None:
        self.stats.send_errors += 1
        logger.debug("link %s: socket error %s", self.name, exc)

    def _new_parser(self) -> mavlink.MAVLink:
        parser = SigningMAVLink(None, srcSystem=self.mav.srcSystem, srcComponent=self.mav.srcComponent)
        parser.robust_parsing = True
        parser.signing = self.mav.signing
        return parser

    def take_raw(self, msg_ids: Iterable[int], receiver: RawReceiver | None) -> bool:
        """From now on hand the unsigned MAVLink 2 frames of ``msg_ids`` to ``receiver`` as bytes,
        once per datagram, instead of decoding them (see "Raw frames" in the module docstring);
        ``receiver`` None restores decoding for all. Exceptions from ``receiver`` are logged and
        counted in ``stats.callback_errors``. Returns whether frames will be handed raw at all:
        False on a signing link and on a TCP link, which keep decoding everything.

        Raises ValueError for an id the dialect does not know and for HEARTBEAT (``stats`` keeps
        each sender's last one decoded)."""
        crc_extra: dict[int, bytes] = {}
        for msg_id in msg_ids:
            msg_class = mavlink.mavlink_map.get(msg_id)
            if msg_class is None or msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                raise ValueError(f"link {self.name}: cannot take message id {msg_id} raw")
            crc_extra[msg_id] = bytes((msg_class.crc_extra,))
        if receiver is None or not self._takes_raw():
            self._raw_crc_extra, self._raw_receiver = {}, None
            return False
        self._raw_crc_extra, self._raw_receiver = crc_extra, receiver
        return True

    def _takes_raw(self) -> bool:
        """Whether this kind of link can hand frames raw (a signing link never does)."""
        return self.mav.signing.secret_key is None

    def decode_raw(self, frame: bytes) -> Message | None:
        """Decode one frame handed raw with pymavlink (a receiver's fallback for a frame its batch
        decoder does not take); None if pymavlink rejects it. Counts nothing: the link already did."""
        try:
            return self._new_parser().decode(bytearray(frame))
        except mavlink.MAVError:
            return None

    @property
    def bound_sources(self) -> dict[tuple[int, int], object]:
        """With ``bind_sources``: each sender ``(sysid, compid)`` and the address (UDP) or connection
        (TCP) it is bound to."""
        return dict(self._bound)

    def _count_foreign(self, key: tuple[int, int], origin: object) -> None:
        self.stats.foreign_drops += 1
        if key not in self.foreign_sources and len(self.foreign_sources) < FOREIGN_SOURCES_KEPT:
            self.foreign_sources[key] = origin
        self._foreign_report.count(self.stats.now())

    def _dispatch(self, msgs: Iterable[Message | bytes], origin: object = None) -> int:
        """Count and deliver decoded messages and raw frames (bytes, see :meth:`take_raw`) that came
        from ``origin`` (an address or a connection), in order, dropping bad data and, with
        ``bind_sources``, frames from a sender bound elsewhere. Returns how many were delivered."""
        stats = self.stats
        on_message = self._on_message
        matchers = self._matchers
        tap = self.packet_tap
        bound = self._bound if self._bind_sources else None
        delivered = 0
        raw: list[bytes] = []
        for msg in msgs:
            if msg.__class__ is bytes:
                frame = cast(bytes, msg)
                key = (frame[5], frame[6])
                if bound is not None and bound.setdefault(key, origin) != origin:
                    self._count_foreign(key, origin)
                    continue
                delivered += 1
                stats.record_frame(key, frame[4])
                if tap is not None:
                    tap("rx", frame)
                raw.append(frame)
                continue
            msg = cast(Message, msg)
            header = msg.get_header()
            if header.msgId < 0:  # MAVLink_bad_data (-1) or MAVLink_unknown (-2)
                if getattr(msg, "reason", None) == SIGNATURE_REJECTED:
                    stats.signing_rejects += 1
                else:
                    stats.parse_errors += 1
                continue
            if bound is not None:
                key = (header.srcSystem, header.srcComponent)
                home = bound.setdefault(key, origin)
                if home != origin:
                    self._count_foreign(key, origin)
                    continue
            delivered += 1
            stats.record(msg, header)
            if tap is not None:
                tap("rx", msg.get_msgbuf())
            if on_message is not None:
                try:
                    on_message(msg)
                except Exception:
                    stats.callback_errors += 1
                    logger.exception("link %s: on_message failed on %s", self.name, msg.get_type())
            if matchers:
                for matcher in tuple(matchers.values()):
                    matcher.offer(msg)
        if raw:
            assert self._raw_receiver is not None
            try:
                self._raw_receiver(raw, origin)
            except Exception:
                stats.callback_errors += 1
                logger.exception("link %s: the raw receiver failed on %d frames", self.name, len(raw))
        return delivered

    def wait_for(self, predicate: Predicate, timeout_s: float) -> asyncio.Future[Message]:
        """A future for the first message matching ``predicate``, registered immediately.

        Create it, then send the request, then await it. It fails with LinkTimeout after
        ``timeout_s`` (counted from now) and with LinkClosed if the link closes; cancel it
        if you stop waiting. An exception raised by ``predicate`` fails the future.
        """
        if self._closed:
            raise LinkClosed(f"link {self.name} is closed")
        loop = asyncio.get_running_loop()
        future: asyncio.Future[Message] = loop.create_future()
        key = next(self._keys)
        self._matchers[key] = _Waiter(predicate, future)
        timer = loop.call_later(timeout_s, self._expire, future, timeout_s)
        future.add_done_callback(functools.partial(self._forget, key, timer))
        return future

    def subscribe(self, predicate: Predicate) -> Subscription:
        """Queue every message matching ``predicate`` from now until the subscription closes."""
        if self._closed:
            raise LinkClosed(f"link {self.name} is closed")
        key = next(self._keys)
        subscription = Subscription(self, key, predicate)
        self._matchers[key] = subscription
        return subscription

    def _expire(self, future: asyncio.Future[Message], timeout_s: float) -> None:
        if not future.done():
            future.set_exception(LinkTimeout(f"link {self.name}: nothing matched within {timeout_s:g} s"))

    def _forget(self, key: int, timer: asyncio.TimerHandle, _future: asyncio.Future[Message]) -> None:
        timer.cancel()
        self._matchers.pop(key, None)

    def close(self) -> None:
        """Close the sockets and fail pending waiters with LinkClosed; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._close_transports()
        error = LinkClosed(f"link {self.name} closed")
        for matcher in tuple(self._matchers.values()):
            matcher.fail(error)
        self._matchers.clear()

    @abc.abstractmethod
    def _close_transports(self) -> None:
        """Close the sockets; call _transport_closed once they are all released."""

    def _transport_closed(self) -> None:
        if not self._closed_future.done():
            self._closed_future.set_result(None)

    async def wait_closed(self) -> None:
        """Wait until the sockets are released after :meth:`close`."""
        await self._closed_future

    async def aclose(self) -> None:
        """Close and wait until the sockets are released."""
        self.close()
        await self.wait_closed()

    async def __aenter__(self) -> Link:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()


class UdpLink(Link, asyncio.DatagramProtocol):
    """``udpin`` / ``udpout``: one datagram socket; see the module docstring."""

    def __init__(self, spec: ConnectionSpec, **kwargs: Any) -> None:
        super().__init__(spec, **kwargs)
        self._transport: asyncio.DatagramTransport | None = None
        self._parser = self._new_parser()
        self._learn_peers = spec.scheme == "udpin"
        self._peers: dict[Address, None] = {}
        self._destinations: dict[Address, None] = {}
        self._targets: tuple[Address, ...] = ()
        self._paused = False
        self._corked: list[bytes] | None = None  # frames held by cork() until uncork()
        self.rx_impairment: Impairment | None = None
        self.tx_impairment: Impairment | None = None
        self.receive_buffer_bytes: int | None = None  # SO_RCVBUF asked for at open (None: the system's)
        self._drain_socket: socket.socket | None = None

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        spec = self.spec
        try:
            if spec.scheme == "udpin":
                await loop.create_datagram_endpoint(lambda: self, local_addr=(spec.host, spec.port))
            else:
                infos = await loop.getaddrinfo(spec.host, spec.port, type=socket.SOCK_DGRAM)
                family, _, _, _, sockaddr = infos[0]
                remote = (str(sockaddr[0]), int(sockaddr[1]))
                # Connected: the kernel takes datagrams from this address only (see the module docstring).
                await loop.create_datagram_endpoint(lambda: self, remote_addr=remote, family=family)
                self._destinations[remote] = None
                self._update_targets()
        except OSError as exc:
            raise LinkOpenError(f"cannot open {spec}: {exc}") from exc
        if self.receive_buffer_bytes is not None:
            self.carry_fleet(self.receive_buffer_bytes)

    def carry_fleet(self, receive_buffer_bytes: int = SHARED_RECEIVE_BUFFER_BYTES) -> None:
        """Make this link fit to carry many vehicles: ask for ``receive_buffer_bytes`` of socket buffer
        and drain the socket at each wake-up (see :data:`DRAIN_MAX_DATAGRAMS`). A link of one vehicle
        is better without: behind its clock, it drops stale datagrams rather than queue seconds of them."""
        self.receive_buffer_bytes = receive_buffer_bytes
        sock = self._transport.get_extra_info("socket") if self._transport is not None else None
        if sock is not None and self._drain_socket is None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
            self._drain_socket = sock.dup()  # the same socket, for reads of our own (see datagram_received)
            self._drain_socket.setblocking(False)

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # asyncio's selector datagram transport does not subclass DatagramTransport.
        self._transport = cast(asyncio.DatagramTransport, transport)

    def connection_lost(self, exc: Exception | None) -> None:
        self._transport_closed()

    def error_received(self, exc: Exception) -> None:
        self._socket_error(exc)

    def pause_writing(self) -> None:
        self._paused = True

    def resume_writing(self) -> None:
        self._paused = False

    @property
    def local_address(self) -> Address:
        assert self._transport is not None
        return self._transport.get_extra_info("sockname")[:2]

    @property
    def peers(self) -> tuple[Address, ...]:
        return tuple(self._peers)

    @property
    def destinations(self) -> tuple[Address, ...]:
        """Fixed destinations (the udpout target and those added with add_destination)."""
        return tuple(self._destinations)

    def add_destination(self, host: str, port: int) -> None:
        if self.spec.scheme == "udpout":
            raise LinkError(f"link {self.name}: a udpout link is connected to its one address; "
                            f"use a udpin link to send to more")
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise ValueError(f"link {self.name}: destination host {host!r} must be an IP address") from None
        if not 1 <= port <= 65535:
            raise ValueError(f"link {self.name}: destination port {port} is outside 1..65535")
        self._destinations[(host, port)] = None
        self._update_targets()

    def _update_targets(self) -> None:
        self._targets = tuple(dict.fromkeys([*self._peers, *self._destinations]))

    def _write(self, buf: bytes) -> None:
        if not self._targets:
            return  # nobody to send to yet (a udpin link before its first peer)
        if self._corked is not None:
            self._corked.append(buf)
        elif self.tx_impairment is not None:
            self.tx_impairment.process(buf, self._send_datagram)
        else:
            self._send_datagram(buf)

    def cork(self) -> None:
        """Hold every frame sent from now until :meth:`uncork`, which sends them packed."""
        if self._corked is None:
            self._corked = []

    def uncork(self) -> None:
        """Send the frames held since :meth:`cork`, in order, several to a datagram of at most
        :data:`MAX_DATAGRAM_BYTES`; from now on each frame goes at once again."""
        frames, self._corked = self._corked, None
        if not frames or self._closed:
            return
        datagram: list[bytes] = []
        size = 0
        for frame in frames:
            if size + len(frame) > MAX_DATAGRAM_BYTES and datagram:
                self._send_packed(datagram)
                datagram, size = [], 0
            datagram.append(frame)
            size += len(frame)
        self._send_packed(datagram)

    def _send_packed(self, frames: list[bytes]) -> None:
        buf = frames[0] if len(frames) == 1 else b"".join(frames)
        if self.tx_impairment is not None:
            self.tx_impairment.process(buf, functools.partial(self._send_datagram, frames=len(frames)))
        else:
            self._send_datagram(buf, len(frames))

    def _send_datagram(self, buf: bytes, frames: int = 1) -> None:
        transport = self._transport
        stats = self.stats
        assert transport is not None
        if transport.is_closing():
            return  # a frame the impairment held back past the close
        if self._paused:
            stats.send_errors += len(self._targets) * frames
            return
        connected = self.spec.scheme == "udpout"
        for address in self._targets:
            errors = stats.send_errors
            # reports OSError through error_received; a connected socket takes no address
            transport.sendto(buf, None if connected else address)
            if stats.send_errors == errors:
                stats.tx_packets += frames
                stats.tx_bytes += len(buf)

    def impair(self, config: ImpairmentConfig, *, seed: int, time_scale: float = 1.0) -> None:
        """Pass every datagram received and every frame sent through a seeded :class:`Impairment`
        (one per direction, seeds ``2·seed`` and ``2·seed + 1``); delays are scaled by ``time_scale``."""
        self.rx_impairment = Impairment(config, seed=2 * seed, time_scale=time_scale)
        self.tx_impairment = Impairment(config, seed=2 * seed + 1, time_scale=time_scale)

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self._take(data, addr)
        drain = self._drain_socket
        if drain is None:
            return
        for _ in range(DRAIN_MAX_DATAGRAMS):
            if self._closed:
                return
            try:
                data, addr = drain.recvfrom(_MAX_UDP_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._socket_error(exc)
                return
            self._take(data, addr)

    def _take(self, data: bytes, addr: tuple[Any, ...]) -> None:
        if self._closed:
            return
        self.stats.rx_bytes += len(data)
        if self.rx_impairment is not None:
            self.rx_impairment.process(data, functools.partial(self._receive, addr=addr))
        else:
            self._receive(data, addr)

    def _receive(self, data: bytes, addr: tuple[Any, ...]) -> None:
        if self._closed:
            return  # a datagram the impairment held back past the close
        parser = self._parser
        frames = _split_v2_frames(data)
        peer = addr[:2]
        if frames is not None:
            # The rule on UDP: decode each frame at once (pymavlink's decode checks CRC and signature),
            # skipping the byte-wise parser, a third of the cost of a small message.
            msgs: list[Message | bytes] | None = []
            assert msgs is not None
            bound = self._bound if self._bind_sources else None
            raw_crc_extra = self._raw_crc_extra
            for frame in frames:
                if bound is not None and bound.get((frame[5], frame[6]), peer) != peer:
                    # Ids bound to another address, read off the header: a flood of them is not even decoded.
                    self._count_foreign((frame[5], frame[6]), peer)
                    continue
                if raw_crc_extra and not frame[2]:  # unsigned: _split_v2_frames let no other flag through
                    crc_extra = raw_crc_extra.get(frame[7] | frame[8] << 8 | frame[9] << 16)
                    if crc_extra is not None and _crc_matches(frame, crc_extra):
                        msgs.append(frame)  # handed raw; a bad CRC is decoded below and counted as ever
                        continue
                try:
                    msgs.append(parser.decode(bytearray(frame)))
                except mavlink.MAVError as reason:
                    msgs.append(mavlink.MAVLink_bad_data(bytearray(frame), reason.message))
            if not msgs:
                return
        else:
            msgs = parser.parse_buffer(data)
        if parser.buf_len():
            # MAVLink frames never span datagrams: what is left is a truncated frame.
            self.stats.parse_errors += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = _PARSER_RESET_LENGTH
        if msgs is None:
            return
        if self._learn_peers and peer not in self._peers:
            # Learn before dispatching, so that a reply sent from on_message reaches the peer; a
            # sender all of whose frames were dropped is forgotten again.
            self._peers[peer] = None
            self._update_targets()
            if not self._dispatch(msgs, peer):
                del self._peers[peer]
                self._update_targets()
            return
        self._dispatch(msgs, peer)

    def _close_transports(self) -> None:
        assert self._transport is not None
        if self._drain_socket is not None:
            self._drain_socket.close()
        self._transport.close()


class _TcpConnection(asyncio.Protocol):
    """One TCP stream of a :class:`TcpLink`, with its own parser."""

    def __init__(self, link: TcpLink) -> None:
        self._link = link
        self._parser = link._new_parser()
        self.transport: asyncio.Transport | None = None
        self.paused = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.Transport, transport)
        self._link._connection_made(self)

    def connection_lost(self, exc: Exception | None) -> None:
        self._link._connection_lost(self)

    def pause_writing(self) -> None:
        self.paused = True

    def resume_writing(self) -> None:
        self.paused = False

    def data_received(self, data: bytes) -> None:
        link = self._link
        if link.closed:
            return
        link.stats.rx_bytes += len(data)
        msgs = self._parser.parse_buffer(data)
        if msgs is not None:
            link._dispatch(msgs, self)


class TcpLink(Link):
    """``tcp`` (one client connection) or ``tcpin`` (a server, any number of clients)."""

    def __init__(self, spec: ConnectionSpec, **kwargs: Any) -> None:
        super().__init__(spec, **kwargs)
        self._server: asyncio.Server | None = None
        self._connections: dict[_TcpConnection, None] = {}

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        spec = self.spec
        factory = functools.partial(_TcpConnection, self)
        try:
            if spec.scheme == "tcpin":
                self._server = await loop.create_server(factory, spec.host, spec.port)
            else:
                await loop.create_connection(factory, spec.host, spec.port)
        except OSError as exc:
            raise LinkOpenError(f"cannot open {spec}: {exc}") from exc

    def _connection_made(self, connection: _TcpConnection) -> None:
        if self._closed:
            assert connection.transport is not None
            connection.transport.close()
            return
        self._connections[connection] = None

    def _connection_lost(self, connection: _TcpConnection) -> None:
        self._connections.pop(connection, None)
        # Its senders may come back on a new connection (a vehicle that reconnects).
        for key in [key for key, origin in self._bound.items() if origin is connection]:
            del self._bound[key]
        if self._closed and not self._connections:
            self._transport_closed()
        elif self._server is None:
            logger.info("link %s: connection closed by the peer", self.name)

    def _takes_raw(self) -> bool:
        return False  # a stream goes through the byte-wise parser, which decodes every frame

    @property
    def local_address(self) -> Address:
        if self._server is not None:
            return self._server.sockets[0].getsockname()[:2]
        for connection in self._connections:
            assert connection.transport is not None
            return connection.transport.get_extra_info("sockname")[:2]
        raise LinkError(f"link {self.name} is not connected")

    @property
    def peers(self) -> tuple[Address, ...]:
        return tuple(
            connection.transport.get_extra_info("peername")[:2]
            for connection in self._connections
            if connection.transport is not None
        )

    def _write(self, buf: bytes) -> None:
        stats = self.stats
        if not self._connections and self._server is None:
            stats.send_errors += 1  # the client's connection is gone
            return
        for connection in self._connections:
            transport = connection.transport
            assert transport is not None
            if connection.paused or transport.is_closing():
                stats.send_errors += 1
                continue
            transport.write(buf)
            stats.tx_packets += 1
            stats.tx_bytes += len(buf)

    def _close_transports(self) -> None:
        for connection in tuple(self._connections):
            assert connection.transport is not None
            connection.transport.close()
        if self._server is not None:
            self._server.close()  # closes the listening sockets at once
        if not self._connections:
            self._transport_closed()


async def open_link(
    url: str,
    *,
    source_system: int,
    source_component: int,
    on_message: Callable[[Message], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    name: str | None = None,
    packet_tap: PacketTap | None = None,
    signing: SigningConfig | None = None,
    bind_sources: bool = False,
    receive_buffer_bytes: int | None = None,
) -> Link:
    """Open a link for a connection string (``udpin:``, ``udpout:``, ``udp:``, ``tcp:``, ``tcpin:``).

    ``source_system`` / ``source_component`` are the ids this link packs with; ``clock``
    timestamps heartbeats in ``stats``; ``name`` (default: the URL) appears in logs and errors;
    ``packet_tap`` sees every frame; ``signing`` signs the link; ``bind_sources`` binds each sender
    to the address or connection it was first heard on (all three in the module docstring);
    ``receive_buffer_bytes`` asks for that socket receive buffer on a UDP link (a link carrying a
    fleet: :data:`SHARED_RECEIVE_BUFFER_BYTES`). Raises ValueError for a bad URL and LinkOpenError when binding or connecting fails.
    """
    spec = parse_connection(url)
    kind = UdpLink if spec.scheme in ("udpin", "udpout") else TcpLink
    link = kind(
        spec,
        source_system=source_system,
        source_component=source_component,
        on_message=on_message,
        clock=clock,
        name=name or url,
        packet_tap=packet_tap,
        signing=signing,
        bind_sources=bind_sources,
    )
    if isinstance(link, UdpLink):
        link.receive_buffer_bytes = receive_buffer_bytes
    await link._open()
    return link
