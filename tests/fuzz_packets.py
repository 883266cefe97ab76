"""Seeded hostile MAVLink traffic for the fuzz tests (issue #7, item 5).

:class:`PacketFuzzer` produces UDP datagrams for one receiver, a vehicle (``audience="vehicle"``:
what a broken or hostile ground station sends it) or the ground station (``audience="gcs"``:
what a broken autopilot, or anyone else on the network, sends it). The mix:

- ``random``: random bytes, sometimes starting with a MAVLink magic byte;
- ``truncated``: a valid frame cut short; ``bitflip``: a valid frame with 1 to 3 bits flipped
  (bad CRC, broken length or magic);
- ``unknown_id``: a well-formed MAVLink 2 frame of a message id the dialect lacks (its CRC
  cannot be checked without a CRC_EXTRA, so the parser reports it as unknown);
- ``concatenated``: two valid frames and garbage in one datagram;
- one message, encoded as MAVLink 2, MAVLink 1, signed with a key nobody has, signed with
  random signature bytes, or with a payload longer than the message's (``encoding``):
  ``absurd`` (to a vehicle: commands, setpoints, SET_MODE, PARAM_SET, stream requests with
  NaN, infinite or huge values, unknown modes and streams; to the GCS: telemetry from its
  autopilot with NaN, infinite or out-of-range fields), ``wrong_target`` (to a vehicle:
  valid, state-changing requests addressed to another system; to the GCS: valid telemetry
  from another system or component), ``random_fields`` (any message of the dialect with
  random payload bytes, addressed elsewhere when it could ask for a change).

Every frame is built with pymavlink's codec (the dialect's message classes, and
``MAVLink_message._pack`` with a made-up CRC_EXTRA for unknown ids); nothing here encodes
MAVLink by hand. Each packet is decoded on a reference pymavlink parser, one datagram at a
time as :class:`protocol.link.UdpLink` does, so :attr:`FuzzPacket.delivered` (valid messages
in it) is exact; a corrupted frame that decodes to anything but its original is drawn again.

The oracle: no packet asks the receiver for a change it should honour. What reaches a
vehicle addressed to it (its system id or broadcast) is either a request that only gets a
reply (parameter reads, pings, ...) or one it must refuse; everything else is addressed to
another system. What reaches the GCS from its autopilot's (system, component) is telemetry
it must refuse. So after any number of packets the receiver's state must be what the test's
valid traffic made it, and its counters must show the drops.
"""
from __future__ import annotations

import collections
import math
import random
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Literal

from protocol import modes
from protocol.dialect import mavlink as M
from sitl_sim.autopilot import ArduCopterAutopilot, Px4Autopilot

Audience = Literal["vehicle", "gcs"]
Message = M.MAVLink_message

NAN, INF = math.nan, math.inf
NON_FINITE = (NAN, INF, -INF)
HUGE = (1e30, -1e30, 3.4e38, -3.4e38, 1e20, -7.7e25, 2.5e15)
SETPOINT_IDS = frozenset({M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT})
COMMAND_IDS = frozenset({M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT})
# Vehicle requests that only ever get a reply: they may reach the vehicle with any content.
REPLY_ONLY_IDS = frozenset({
    M.MAVLINK_MSG_ID_PARAM_REQUEST_READ, M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, M.MAVLINK_MSG_ID_TIMESYNC,
    M.MAVLINK_MSG_ID_PING, M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL,
})
# What the endpoint handles, for random payloads to hit its handlers more often than 1 in 300.
VEHICLE_HANDLED_IDS = (*sorted(REPLY_ONLY_IDS), *sorted(SETPOINT_IDS), *sorted(COMMAND_IDS),
                       M.MAVLINK_MSG_ID_SET_MODE, M.MAVLINK_MSG_ID_PARAM_SET, M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM)
GCS_HANDLED_IDS = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                   M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_HOME_POSITION,
                   M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                   M.MAVLINK_MSG_ID_STATUSTEXT, M.MAVLINK_MSG_ID_COMMAND_ACK, M.MAVLINK_MSG_ID_PARAM_VALUE)
# Commands a vehicle acts on; to the vehicle itself they only go with parameters it must refuse.
STATE_CHANGING_COMMANDS = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_SET_MODE,
                           M.MAV_CMD_SET_MESSAGE_INTERVAL)
REQUEST_COMMANDS = (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_GET_HOME_POSITION,
                    M.MAV_CMD_REQUEST_PROTOCOL_VERSION)
KNOWN_COMMANDS = tuple(sorted(cmd for cmd, entry in M.enums["MAV_CMD"].items() if not entry.name.endswith("ENUM_END")))
UNKNOWN_COMMANDS = tuple(sorted(set(range(1, 65536)) - set(M.enums["MAV_CMD"])))
KNOWN_STREAMS = frozenset(M.enums["MAV_DATA_STREAM"])
UNKNOWN_IDS_V1 = tuple(sorted(set(range(256)) - set(M.mavlink_map)))
PARAMETER_SPECS = {spec.name: spec for cls in (Px4Autopilot, ArduCopterAutopilot) for spec in cls.parameter_specs()}
STREAMED_IDS = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE,
                M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
MESSAGE_CLASSES = tuple(M.mavlink_map[msg_id] for msg_id in sorted(M.mavlink_map))
LAT_MAX_E7, LON_MAX_E7 = 900_000_000, 1_800_000_000
INT32_MAX = 2**31 - 1

KIND_WEIGHTS = {"random": 12, "truncated": 10, "bitflip": 14, "unknown_id": 8, "concatenated": 4,
                "absurd": 26, "wrong_target": 12, "random_fields": 14}
ENCODING_WEIGHTS = {"v2": 58, "v1": 12, "signed": 10, "signed_garbage": 8, "oversized": 12}


@dataclass(frozen=True, slots=True)
class FuzzPacket:
    """One datagram and what it holds.

    ``to_receiver``: its message is addressed to the receiver (a vehicle's system id or
    broadcast; the GCS's own autopilot as sender). ``delivered``: valid messages a
    MAVLink parser decodes from the datagram (0 for garbage).
    """

    data: bytes
    kind: str
    encoding: str | None
    msg_id: int | None
    to_receiver: bool
    delivered: int


def _field_offsets(cls: type[Message]) -> dict[str, int]:
    """Byte offset of each field of ``cls`` in its payload (wire order)."""
    tokens = re.findall(r"(\d*)([a-zA-Z?])", cls.unpacker.format.lstrip("<"))
    offsets, at = {}, 0
    for name, (count, code) in zip(cls.ordered_fieldnames, tokens):
        offsets[name] = at
        at += struct.calcsize(f"<{count}{code}")
    return offsets


_OFFSETS = {cls.id: _field_offsets(cls) for cls in MESSAGE_CLASSES}


class PacketFuzzer:
    """Seeded generator of hostile datagrams for one receiver; iterate :meth:`packets`.

    Args:
        seed: the random seed; the same seed gives the same packets.
        audience: ``"vehicle"`` or ``"gcs"``.
        system_id: the vehicle's system id (audience vehicle), or the GCS's autopilot's.
        component_id: the autopilot's component id (audience gcs).
    """

    def __init__(self, seed: int, *, audience: Audience, system_id: int,
                 component_id: int = M.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.seed = seed
        self.audience = audience
        self.system_id = system_id
        self.component_id = component_id
        self.rng = random.Random(seed)
        self.kinds = collections.Counter()
        self.redrawn = 0
        self._packer = M.MAVLink(None)
        self._signer = M.MAVLink(None)
        self._signer.signing.secret_key = self.rng.randbytes(32)
        self._signer.signing.sign_outgoing = True
        self._reference = M.MAVLink(None)
        self._reference.robust_parsing = True
        self._kinds = list(KIND_WEIGHTS)
        self._kind_weights = list(KIND_WEIGHTS.values())
        self._encodings = list(ENCODING_WEIGHTS)
        self._encoding_weights = list(ENCODING_WEIGHTS.values())

    def __repr__(self) -> str:
        return f"PacketFuzzer(seed={self.seed}, audience={self.audience!r}, system_id={self.system_id})"

    def packets(self, count: int) -> Iterator[FuzzPacket]:
        """``count`` packets; :attr:`kinds` counts them by kind as they are drawn."""
        for _ in range(count):
            packet = self.packet()
            self.kinds[packet.kind] += 1
            yield packet

    def packet(self) -> FuzzPacket:
        """One packet (drawn again while a corruption happens to decode to another message)."""
        while True:
            kind = self.rng.choices(self._kinds, self._kind_weights)[0]
            packet = getattr(self, f"_{kind}")()
            if packet is not None:
                return packet
            self.redrawn += 1

    # ----- the reference parser -----
    def decode(self, data: bytes) -> list[Message]:
        """Valid messages in one datagram, parsed on its own (what a UdpLink delivers)."""
        parser = self._reference
        if _is_one_v2_frame(data):
            try:
                msgs = [parser.decode(bytearray(data))]
            except M.MAVError:
                return []
        else:
            msgs = parser.parse_buffer(data) or []
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = M.HEADER_LEN_V1 + 2
        return [msg for msg in msgs if msg.get_header().msgId >= 0]

    # ----- building blocks -----
    def _float(self) -> float:
        """A value no field should accept: non-finite or huge."""
        return self.rng.choice(NON_FINITE) if self.rng.random() < 0.6 else self.rng.choice(HUGE)

    def _other_system(self) -> int:
        while (sysid := self.rng.randrange(1, 256)) == self.system_id:
            pass
        return sysid

    def _vehicle_target(self) -> int:
        return 0 if self.rng.random() < 0.2 else self.system_id

    def _source(self, trusted: bool) -> tuple[int, int]:
        """Sender ids: for the GCS, its autopilot's when ``trusted``, else anyone else."""
        if self.audience == "vehicle":
            return self.rng.randrange(1, 256), self.rng.randrange(256)
        if trusted:
            return self.system_id, self.component_id
        if self.rng.random() < 0.3:
            while (compid := self.rng.randrange(256)) == self.component_id:
                pass
            return self.system_id, compid
        return self._other_system(), self.rng.randrange(256)

    def _encode(self, msg: Message, src: tuple[int, int], encoding: str) -> bytes:
        packer = self._signer if encoding in ("signed", "signed_garbage") else self._packer
        packer.srcSystem, packer.srcComponent = src
        packer.seq = self.rng.randrange(256)
        if encoding == "v1":
            return msg.pack(packer, force_mavlink1=True)
        if encoding.startswith("signed"):
            packer.signing.link_id = self.rng.randrange(256)
            packer.signing.timestamp = self.rng.randrange(2**48)
            frame = msg.pack(packer)
            if encoding == "signed_garbage":
                frame = frame[:-M.MAVLINK_SIGNATURE_BLOCK_LEN] + self.rng.randbytes(M.MAVLINK_SIGNATURE_BLOCK_LEN)
            return frame
        frame = msg.pack(packer)
        if encoding == "oversized":
            cls = M.mavlink_map[msg.get_msgId()]
            payload = bytes(msg.get_payload()).ljust(cls.unpacker.size, b"\x00")
            extra = self.rng.randbytes(self.rng.randrange(1, max(2, 256 - len(payload))))
            frame = M.MAVLink_message(cls.id, cls.msgname)._pack(packer, cls.crc_extra, (payload + extra)[:255])
        return frame

    def _message(self, kind: str) -> tuple[Message, tuple[int, int], bool]:
        """(message, sender ids, addressed to the receiver) for a message kind."""
        if kind == "random_fields":
            return self._random_payload()
        if self.audience == "vehicle":
            msg = self._absurd_request() if kind == "absurd" else self._foreign_request()
            return msg, self._source(False), kind == "absurd"
        if kind == "absurd":
            return self._absurd_telemetry(), self._source(True), True
        msg = self._foreign_telemetry()
        return msg, self._gcs_source(msg), False

    def _gcs_source(self, msg: Message) -> tuple[int, int]:
        """A sender the GCS must ignore for ``msg``: a STATUSTEXT from any of its vehicle's components counts."""
        while True:
            src = self._source(False)
            if msg.get_msgId() != M.MAVLINK_MSG_ID_STATUSTEXT or src[0] != self.system_id:
                return src

    def _framed(self, kind: str) -> tuple[bytes, Message, str, bool]:
        """A valid frame of a message kind: (frame, its reference decode, encoding, to receiver)."""
        while True:
            msg, src, to_receiver = self._message(kind)
            encoding = self.rng.choices(self._encodings, self._encoding_weights)[0]
            if encoding == "v1" and msg.get_msgId() > 255:
                encoding = "v2"
            frame = self._encode(msg, src, encoding)
            decoded = self.decode(frame)
            assert len(decoded) == 1, (self, kind, encoding, msg)
            if self._still_safe(decoded[0], to_receiver):
                return frame, decoded[0], encoding, to_receiver
            self.redrawn += 1

    def _still_safe(self, msg: Message, to_receiver: bool) -> bool:
        """A random payload addressed elsewhere stays so once decoded (guards against mistakes here)."""
        if to_receiver or self.audience == "gcs":
            return True
        target = getattr(msg, "target_system", None)
        return target is None or target not in (0, self.system_id) or msg.get_msgId() in REPLY_ONLY_IDS

    def _one(self, kind: str) -> FuzzPacket:
        frame, decoded, encoding, to_receiver = self._framed(kind)
        return FuzzPacket(frame, kind, encoding, decoded.get_msgId(), to_receiver, 1)

    def _corrupted(self, kind: str, corrupt) -> FuzzPacket | None:
        frame, original, encoding, to_receiver = self._framed(self.rng.choice(("absurd", "wrong_target",
                                                                                "random_fields")))
        data = corrupt(bytearray(frame))
        decoded = self.decode(data)
        if any(not _same(msg, original) for msg in decoded):
            return None  # the damage made another valid message: draw again
        return FuzzPacket(data, kind, encoding, original.get_msgId(), to_receiver, len(decoded))

    # ----- the kinds -----
    def _absurd(self) -> FuzzPacket:
        return self._one("absurd")

    def _wrong_target(self) -> FuzzPacket:
        return self._one("wrong_target")

    def _random_fields(self) -> FuzzPacket:
        return self._one("random_fields")

    def _random_payload(self) -> tuple[Message, tuple[int, int], bool]:
        rng = self.rng
        handled = VEHICLE_HANDLED_IDS if self.audience == "vehicle" else GCS_HANDLED_IDS
        cls = M.mavlink_map[rng.choice(handled)] if rng.random() < 0.3 else rng.choice(MESSAGE_CLASSES)
        payload = bytearray(rng.randbytes(cls.unpacker.size))
        offsets = _OFFSETS[cls.id]
        if self.audience == "vehicle" and "target_system" in offsets and cls.id not in REPLY_ONLY_IDS:
            payload[offsets["target_system"]] = self._other_system()
        msg = M.MAVLink_message(cls.id, cls.msgname)
        # A generic message packs any payload with the class's CRC_EXTRA: pymavlink's own _pack.
        msg.pack = lambda mav, force_mavlink1=False: msg._pack(mav, cls.crc_extra, bytes(payload), force_mavlink1)
        return msg, self._source(False) if self.audience == "vehicle" else self._gcs_source(msg), False

    def _random(self) -> FuzzPacket | None:
        rng = self.rng
        data = bytearray(rng.randbytes(rng.randrange(1, 300)))
        if rng.random() < 0.5:
            data[0] = rng.choice((M.PROTOCOL_MARKER_V1, M.PROTOCOL_MARKER_V2))
        if self.decode(bytes(data)):
            return None
        return FuzzPacket(bytes(data), "random", None, None, False, 0)

    def _unknown_id(self) -> FuzzPacket:
        rng = self.rng
        v1 = rng.random() < 0.2
        while True:
            msg_id = rng.choice(UNKNOWN_IDS_V1) if v1 else rng.randrange(2**24)
            if msg_id not in M.mavlink_map:
                break
        packer = self._packer
        packer.srcSystem, packer.srcComponent, packer.seq = rng.randrange(1, 256), rng.randrange(256), rng.randrange(256)
        payload = rng.randbytes(rng.randrange(1, 256))
        data = M.MAVLink_message(msg_id, "UNKNOWN")._pack(packer, rng.randrange(256), payload, force_mavlink1=v1)
        assert not self.decode(data)
        return FuzzPacket(data, "unknown_id", "v1" if v1 else "v2", msg_id, False, 0)

    def _truncated(self) -> FuzzPacket | None:
        return self._corrupted("truncated", lambda frame: bytes(frame[:self.rng.randrange(1, len(frame))]))

    def _bitflip(self) -> FuzzPacket | None:
        def flip(frame: bytearray) -> bytes:
            for _ in range(self.rng.randrange(1, 4)):
                frame[self.rng.randrange(len(frame))] ^= 1 << self.rng.randrange(8)
            return bytes(frame)
        return self._corrupted("bitflip", flip)

    def _concatenated(self) -> FuzzPacket | None:
        first, _, _, _ = self._framed("wrong_target")
        second, _, _, _ = self._framed("wrong_target")
        garbage = bytes(b for b in self.rng.randbytes(self.rng.randrange(1, 40))
                        if b not in (M.PROTOCOL_MARKER_V1, M.PROTOCOL_MARKER_V2))
        data = first + (garbage or b"\x00") + second
        if len(self.decode(data)) != 2:
            return None
        return FuzzPacket(data, "concatenated", None, None, False, 2)

    # ----- to a vehicle -----
    def _absurd_request(self) -> Message:
        """A request to the vehicle that it must refuse (or, for requests, only answer)."""
        rng = self.rng
        choice = rng.randrange(7)
        if choice == 0:
            return self._absurd_command()
        if choice == 1:
            return self._absurd_local_target()
        if choice == 2:
            return self._absurd_global_target()
        if choice == 3:
            return M.MAVLink_set_mode_message(self._vehicle_target(), rng.randrange(256), self._unknown_custom_mode())
        if choice == 4:
            return self._absurd_param_set()
        if choice == 5:
            stream = rng.choice([s for s in range(256) if s not in KNOWN_STREAMS])
            return M.MAVLink_request_data_stream_message(self._vehicle_target(), rng.randrange(256), stream,
                                                         rng.randrange(65536), rng.randrange(256))
        return self._absurd_command()

    def _absurd_command(self) -> Message:
        rng = self.rng
        params = [self._float() for _ in range(7)]
        pick = rng.random()
        if pick < 0.45:
            command = rng.choice(STATE_CHANGING_COMMANDS)
            if command == M.MAV_CMD_NAV_TAKEOFF:
                params[6] = rng.choice((INF, -INF) + HUGE)  # a NaN altitude is PX4's MIS_TAKEOFF_ALT, not absurd
            if command == M.MAV_CMD_SET_MESSAGE_INTERVAL and rng.random() < 0.5:
                params[0] = float(rng.choice(STREAMED_IDS))  # a real stream, at an interval that is no number
                params[1] = rng.choice(NON_FINITE)
        elif pick < 0.7:
            command = rng.choice(REQUEST_COMMANDS)
            if rng.random() < 0.5:
                params[0] = float(rng.choice(STREAMED_IDS))
        else:
            command = rng.choice(UNKNOWN_COMMANDS)
            if rng.random() < 0.5:
                params = [rng.uniform(-1e3, 1e3) for _ in range(7)]
        target, component = self._vehicle_target(), rng.randrange(256)
        if rng.random() < 0.5:
            return M.MAVLink_command_long_message(target, component, command, rng.randrange(256), *params)
        x, y = rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31)
        return M.MAVLink_command_int_message(target, component, rng.randrange(256), command, rng.randrange(256),
                                             rng.randrange(256), *params[:4], x, y, params[6])

    def _absurd_local_target(self) -> Message:
        rng = self.rng
        values = [self._float() for _ in range(11)]
        return M.MAVLink_set_position_target_local_ned_message(
            rng.randrange(2**32), self._vehicle_target(), rng.randrange(256), rng.randrange(256),
            rng.randrange(65536), *values)

    def _absurd_global_target(self) -> Message:
        rng = self.rng
        lat = rng.choice((-1, 1)) * rng.randrange(LAT_MAX_E7 + 1, INT32_MAX + 1)
        lon = rng.randrange(-INT32_MAX, INT32_MAX + 1)
        return M.MAVLink_set_position_target_global_int_message(
            rng.randrange(2**32), self._vehicle_target(), rng.randrange(256), rng.randrange(256),
            rng.randrange(65536), lat, lon, *[self._float() for _ in range(9)])

    def _unknown_custom_mode(self) -> int:
        while True:
            custom = self.rng.randrange(2**32) if self.rng.random() < 0.7 else self.rng.randrange(64)
            if modes.px4_mode_name(custom) not in modes.PX4_MODES and \
                    modes.copter_mode_name(custom) not in modes.COPTER_MODES:
                return custom

    def _absurd_param_set(self) -> Message:
        rng = self.rng
        pick = rng.random()
        if pick < 0.5:
            name = rng.choice(list(PARAMETER_SPECS)).encode()
            if rng.random() < 0.3 and len(name) < 15:
                name += b"\x00" + rng.randbytes(15 - len(name))  # junk after the terminator
            value = self._float()
        else:
            while True:
                length = rng.choice((0, 16, rng.randrange(1, 17)))
                name = rng.randbytes(length) if rng.random() < 0.5 else \
                    bytes(rng.randrange(0x21, 0x7F) for _ in range(length))
                if name.split(b"\x00", 1)[0].decode("ascii", errors="replace") not in PARAMETER_SPECS:
                    break
            value = self._float() if rng.random() < 0.5 else rng.uniform(-100, 100)
        return M.MAVLink_param_set_message(self._vehicle_target(), rng.randrange(256), name, value,
                                           rng.randrange(256))

    def _foreign_request(self) -> Message:
        """A valid request that changes a vehicle's state, addressed to another system."""
        rng = self.rng
        target, component = self._other_system(), rng.choice((0, 1, rng.randrange(256)))
        choice = rng.randrange(6)
        if choice == 0:
            command, params = rng.choice((
                (M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0)), (M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196)),
                (M.MAV_CMD_NAV_LAND, ()), (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, ()),
                (M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, 0, 0, NAN)),
                (M.MAV_CMD_DO_SET_MODE, (1, 6, 0)), (M.MAV_CMD_DO_SET_MODE, (1, 4, 0)),
                (M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1)),
                (M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_HEARTBEAT, 1e5)),
                (rng.choice(KNOWN_COMMANDS), tuple(rng.uniform(-10, 10) for _ in range(7)))))
            p = [float(v) for v in params] + [0.0] * (7 - len(params))
            if rng.random() < 0.5:
                return M.MAVLink_command_long_message(target, component, command, 0, *p)
            return M.MAVLink_command_int_message(target, component, M.MAV_FRAME_GLOBAL, command, 0, 0,
                                                 *p[:4], int(p[4]), int(p[5]), p[6])
        if choice == 1:
            custom = rng.choice((modes.px4_custom_mode(rng.choice(list(modes.PX4_MODES))),
                                 rng.choice(list(modes.COPTER_MODES.values()))))
            return M.MAVLink_set_mode_message(target, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom)
        if choice == 2:
            spec = rng.choice(list(PARAMETER_SPECS.values()))
            value = rng.uniform(spec.minimum, spec.maximum)
            return M.MAVLink_param_set_message(target, component, spec.name.encode(), value, spec.param_type)
        if choice == 3:
            return M.MAVLink_request_data_stream_message(target, component, rng.choice(sorted(KNOWN_STREAMS)),
                                                         rng.randrange(1, 51), rng.randrange(2))
        if choice == 4:
            return M.MAVLink_set_position_target_local_ned_message(
                0, target, component, M.MAV_FRAME_LOCAL_NED, 0b110111111000,
                rng.uniform(-50, 50), rng.uniform(-50, 50), -rng.uniform(1, 30), 0, 0, 0, 0, 0, 0, 0, 0)
        return M.MAVLink_set_position_target_global_int_message(
            0, target, component, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000,
            int(47.3977 * 1e7) + rng.randrange(-1000, 1000), int(8.5456 * 1e7) + rng.randrange(-1000, 1000),
            rng.uniform(1, 30), 0, 0, 0, 0, 0, 0, 0, 0)

    # ----- to the GCS -----
    def _absurd_telemetry(self) -> Message:
        """Telemetry from the GCS's own autopilot that it must refuse: NaN, infinite, off the globe."""
        rng = self.rng
        choice = rng.randrange(5)
        t_ms = rng.randrange(2**32)
        if choice == 0:
            values = [rng.uniform(-100, 100) for _ in range(6)]
            for i in rng.sample(range(6), rng.randrange(1, 7)):
                values[i] = rng.choice(NON_FINITE)
            return M.MAVLink_local_position_ned_message(t_ms, *values)
        if choice == 1:
            values = [rng.uniform(-3, 3) for _ in range(6)]
            for i in rng.sample(range(2), rng.randrange(1, 3)):  # roll, pitch: what the GCS reads
                values[i] = rng.choice(NON_FINITE)
            return M.MAVLink_attitude_message(t_ms, *values)
        lat, lon = self._off_the_globe()
        if choice == 2:
            xyz = [rng.uniform(-10, 10) for _ in range(3)]
            if rng.random() < 0.5:
                xyz[rng.randrange(3)] = rng.choice(NON_FINITE)
                lat, lon = int(47.39 * 1e7), int(8.54 * 1e7)
            return M.MAVLink_home_position_message(lat, lon, rng.randrange(-2**31, 2**31), *xyz, [1.0, 0.0, 0.0, 0.0],
                                                   0.0, 0.0, 0.0, rng.randrange(2**64))
        if choice == 3:
            return M.MAVLink_gps_global_origin_message(lat, lon, rng.randrange(-2**31, 2**31), rng.randrange(2**64))
        return M.MAVLink_global_position_int_message(t_ms, lat, lon, rng.randrange(-2**31, 2**31),
                                                     rng.randrange(-2**31, 2**31), 0, 0, 0, rng.randrange(65536))

    def _off_the_globe(self) -> tuple[int, int]:
        rng = self.rng
        if rng.random() < 0.5:
            return rng.choice((-1, 1)) * rng.randrange(LAT_MAX_E7 + 1, INT32_MAX + 1), 0
        return 0, rng.choice((-1, 1)) * rng.randrange(LON_MAX_E7 + 1, INT32_MAX + 1)

    def _foreign_telemetry(self) -> Message:
        """Valid telemetry from a system or component the GCS does not follow."""
        rng = self.rng
        choice = rng.randrange(6)
        if choice == 0:
            return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                               M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                               modes.px4_custom_mode("OFFBOARD"), M.MAV_STATE_ACTIVE, 3)
        if choice == 1:
            return M.MAVLink_local_position_ned_message(rng.randrange(2**32), *[rng.uniform(-1e3, 1e3)
                                                                               for _ in range(6)])
        if choice == 2:
            return M.MAVLink_gps_global_origin_message(int(10.0 * 1e7), int(20.0 * 1e7), 0, 0)
        if choice == 3:
            return M.MAVLink_attitude_message(rng.randrange(2**32), 1.0, 1.0, 0, 0, 0, 0)
        if choice == 4:
            return M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_IN_AIR)
        return M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, rng.randbytes(50))


def _is_one_v2_frame(data: bytes) -> bool:
    """Exactly one MAVLink 2 frame by its header: pymavlink's decode takes it at once, as the link does."""
    if len(data) < M.HEADER_LEN_V2 + 2 or data[0] != M.PROTOCOL_MARKER_V2 or data[2] & ~M.MAVLINK_IFLAG_SIGNED:
        return False
    signature = M.MAVLINK_SIGNATURE_BLOCK_LEN if data[2] & M.MAVLINK_IFLAG_SIGNED else 0
    return len(data) == data[1] + M.HEADER_LEN_V2 + 2 + signature


def _same(msg: Message, original: Message) -> bool:
    """Whether a decoded message is ``original`` (same id, sender and payload)."""
    return (msg.get_msgId() == original.get_msgId() and msg.get_srcSystem() == original.get_srcSystem()
            and msg.get_srcComponent() == original.get_srcComponent()
            and bytes(msg.get_payload()).rstrip(b"\x00") == bytes(original.get_payload()).rstrip(b"\x00"))


@dataclass
class FuzzTotals:
    """What a run of packets holds, summed: what the receiver's counters must show."""

    datagrams: int = 0
    bytes: int = 0
    delivered: int = 0
    garbage_datagrams: int = 0  # datagrams holding no valid message at all
    # message id -> delivered messages addressed to the receiver
    to_receiver: collections.Counter = field(default_factory=collections.Counter)

    def add(self, packet: FuzzPacket) -> None:
        self.datagrams += 1
        self.bytes += len(packet.data)
        self.delivered += packet.delivered
        if packet.delivered == 0:
            self.garbage_datagrams += 1
        elif packet.to_receiver:
            self.to_receiver[packet.msg_id] += packet.delivered

    def addressed(self, msg_ids: frozenset[int] | set[int]) -> int:
        """Delivered messages addressed to the receiver with one of ``msg_ids``."""
        return sum(n for msg_id, n in self.to_receiver.items() if msg_id in msg_ids)
