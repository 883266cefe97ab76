"""protocol.batch_codec against pymavlink, the codec of record: same bytes out, same values in.

Every property compares with pymavlink itself: ``msg.pack(mav)`` plus ``Link.send``'s sequence
increment on a twin codec in the same state, and a fresh robust parser's ``parse_buffer``.
Floats are compared by bit pattern (NaN payloads, -0.0 and subnormals included).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol import batch_codec
from protocol.batch_codec import BATCH_MESSAGES, BatchCodecError, pack_frames, unpack_frames
from protocol.dialect import mavlink as M
from protocol.signing import SigningMAVLink

FLT_MAX = float(np.finfo(np.float32).max)
# A double rounds to float32 infinity (and struct.pack('<f') refuses it) from FLT_MAX + half an ulp up.
FLT_HALF_ULP_AT_MAX = 2.0 ** 103
FLOAT32_ROUNDING_EDGES = [
    FLT_MAX, np.nextafter(FLT_MAX + FLT_HALF_ULP_AT_MAX, 0.0), 2.0 ** -149, 2.0 ** -150, 1.5 * 2.0 ** -149,
    np.nextafter(2.0 ** -150, 1.0), 2.0 ** -126, np.nextafter(2.0 ** -126, 0.0), -0.0, 1.0 + 2.0 ** -24,
]


def _double(bits: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", bits))[0]


# Quiet and signalling NaNs of either sign, with any payload.
NAN_PAYLOADS = st.builds(lambda sign, mantissa: _double(sign << 63 | 0x7FF << 52 | mantissa),
                         st.integers(0, 1), st.integers(1, 2 ** 52 - 1))
PACKABLE_FLOATS = st.one_of(
    st.floats(width=32),  # every float32 value: NaN, ±inf, -0.0 and subnormals included
    st.floats(min_value=-FLT_MAX, max_value=FLT_MAX),  # doubles that struct.pack('<f') rounds
    st.sampled_from(FLOAT32_ROUNDING_EDGES + [-v for v in FLOAT32_ROUNDING_EDGES]),
    NAN_PAYLOADS,
)
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

SPT = M.MAVLink_set_position_target_local_ned_message


def _is_integer(msg_class: type[M.MAVLink_message], name: str) -> bool:
    return msg_class.fieldtypes[msg_class.fieldnames.index(name)] not in ("float", "double")


def _integer_range(msg_class: type[M.MAVLink_message], name: str) -> tuple[int, int]:
    info = np.iinfo(msg_class.fieldtypes[msg_class.fieldnames.index(name)].removesuffix("_t"))
    return int(info.min), int(info.max)


def field_values(msg_class: type[M.MAVLink_message], name: str) -> st.SearchStrategy[float]:
    """Values ``pack_frames`` and pymavlink both take for one field (integers over the type's range,
    some with a fraction that ``int()`` drops)."""
    if not _is_integer(msg_class, name):
        return PACKABLE_FLOATS
    low, high = _integer_range(msg_class, name)
    whole = st.one_of(st.integers(low, high), st.sampled_from([low, high])).map(float)
    fractional = st.floats(min_value=low - 0.99, max_value=high + 0.99, allow_nan=False)
    return st.one_of(whole, fractional)


def rows_of(msg_class: type[M.MAVLink_message], n: int) -> st.SearchStrategy[list[tuple[float, ...]]]:
    """``n`` rows of field values, some ending in zeros so that truncation varies."""
    row = st.tuples(*(field_values(msg_class, name) for name in msg_class.fieldnames))
    tail = st.integers(0, len(msg_class.fieldnames))
    zeroed = st.tuples(row, tail).map(lambda rt: rt[0][:rt[1]] + (0.0,) * (len(rt[0]) - rt[1]))
    return st.lists(st.one_of(row, zeroed), min_size=n, max_size=n)


def pymavlink_message(msg_class: type[M.MAVLink_message], row: tuple[float, ...]) -> M.MAVLink_message:
    """The message the pymavlink path builds from a row (integer fields through ``int()``)."""
    return msg_class(*(int(v) if _is_integer(msg_class, name) else v for name, v in zip(msg_class.fieldnames, row)))


@dataclass(frozen=True)
class SenderSpec:
    """One codec's state; ``signing`` is (key, link id, timestamp, wall-clock class) or None."""

    system: int
    component: int
    seq: int
    signing: tuple[bytes, int, int, bool] | None

    def build(self) -> M.MAVLink:
        wall_clock = self.signing is not None and self.signing[3]
        cls = SigningMAVLink if wall_clock else M.MAVLink
        mav = cls(None, srcSystem=self.system, srcComponent=self.component)
        mav.seq = self.seq
        if self.signing is not None:
            key, link_id, timestamp, _ = self.signing
            mav.signing.secret_key, mav.signing.link_id, mav.signing.timestamp = key, link_id, timestamp
            mav.signing.sign_outgoing = True
        return mav


SIGNING = st.tuples(st.binary(min_size=32, max_size=32), st.integers(0, 255),
                    st.one_of(st.integers(0, 2 ** 48 + 10), st.integers(2 ** 48, 2 ** 63)), st.booleans())
SENDERS = st.builds(SenderSpec, st.integers(0, 255), st.integers(0, 255), st.integers(0, 255),
                    st.one_of(st.none(), SIGNING))


class FakeWallClock:
    """A signing clock that moves on by ``step`` every time it is read, so that reading it more or
    fewer times than pymavlink does changes the bytes."""

    def __init__(self, start: int, step: int) -> None:
        self.now, self.step = start, step

    def __call__(self) -> int:
        self.now += self.step
        return self.now


def state(mav: M.MAVLink) -> tuple[int, int]:
    """A codec's seq and its stored signing timestamp (not the wall-clock reading)."""
    signing = mav.signing
    return mav.seq, getattr(signing, "_timestamp", signing.timestamp)


Batch = tuple[type[M.MAVLink_message], list[SenderSpec], list[int], list[tuple[float, ...]]]


@st.composite
def batches(draw: st.DrawFn) -> Batch:
    """A message class, a pool of codecs, which codec sends each frame (repeats allowed), the rows."""
    msg_class = draw(st.sampled_from(BATCH_MESSAGES))
    pool = draw(st.lists(SENDERS, min_size=1, max_size=12))
    n = draw(st.sampled_from([0, 1]) | st.integers(0, 24))
    distinct = draw(st.booleans()) and n <= len(pool)
    order = (draw(st.permutations(range(len(pool))))[:n] if distinct
             else draw(st.lists(st.integers(0, len(pool) - 1), min_size=n, max_size=n)))
    return msg_class, pool, order, draw(rows_of(msg_class, n))


@SETTINGS
@given(batch=batches(), clock_start=st.integers(0, 2 ** 47), clock_step=st.integers(1, 1000))
def test_pack_frames_gives_pymavlinks_bytes_and_sender_state(batch: Batch, clock_start: int, clock_step: int) -> None:
    msg_class, pool, order, rows = batch
    expected_codecs = [spec.build() for spec in pool]
    with mock.patch("protocol.signing.signing_timestamp_now", FakeWallClock(clock_start, clock_step)):
        expected = []
        for k, row in zip(order, rows):
            mav = expected_codecs[k]
            expected.append(pymavlink_message(msg_class, row).pack(mav))
            mav.seq = (mav.seq + 1) & 0xFF
    codecs = [spec.build() for spec in pool]
    array = np.array(rows, dtype=float).reshape(len(rows), len(msg_class.fieldnames))
    with mock.patch("protocol.signing.signing_timestamp_now", FakeWallClock(clock_start, clock_step)):
        frames = pack_frames(msg_class, [codecs[k] for k in order], array)
    assert frames == expected
    assert all(type(f) is bytes for f in frames)
    assert [state(m) for m in codecs] == [state(m) for m in expected_codecs]


def float_bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def decoded(msg_class: type[M.MAVLink_message], frame: bytes) -> M.MAVLink_message | None:
    """The message pymavlink gives for this frame alone, when the batch path must give it too:
    exactly one unsigned MAVLink 2 message of ``msg_class``, every byte of the frame consumed."""
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(frame) or []
    except Exception:  # pymavlink raising is pymavlink refusing the frame
        return None
    if (len(msgs) != 1 or parser.buf_len() != 0 or frame[:1] != bytes([M.PROTOCOL_MARKER_V2])
            or msgs[0].get_msgId() != msg_class.id or msgs[0].get_header().incompat_flags & M.MAVLINK_IFLAG_SIGNED):
        return None
    return msgs[0]


def assert_reads_like_pymavlink(msg_class: type[M.MAVLink_message], frames: list[bytes]) -> None:
    """``unpack_frames`` is valid exactly where :func:`decoded` gives a message, with its values and ids."""
    out = unpack_frames(msg_class, frames)
    assert out.fields.shape == (len(frames), len(msg_class.fieldnames))
    assert out.fields.dtype == np.float64
    for k, frame in enumerate(frames):
        msg = decoded(msg_class, frame)
        assert out.valid[k] == (msg is not None), frame.hex()
        if msg is None:
            continue
        expected = np.array([getattr(msg, name) for name in msg_class.fieldnames], dtype=np.float64)
        np.testing.assert_array_equal(float_bits(out.fields[k]), float_bits(expected))
        assert (out.src_system[k], out.src_component[k], out.seq[k]) == (
            msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq())


@SETTINGS
@given(batch=batches())
def test_unpack_frames_reads_what_pymavlink_decodes(batch: Batch) -> None:
    msg_class, pool, order, rows = batch
    codecs = [spec.build() for spec in pool]
    frames = []
    for k, row in zip(order, rows):
        frames.append(pymavlink_message(msg_class, row).pack(codecs[k]))
        codecs[k].seq = (codecs[k].seq + 1) & 0xFF
    out = unpack_frames(msg_class, frames)
    signed = [pool[k].signing is not None for k in order]
    # Signed frames are pymavlink's to check; every unsigned one pymavlink made is valid.
    assert out.valid.tolist() == [not s for s in signed]
    assert_reads_like_pymavlink(msg_class, frames)


def crc(data: bytes, crc_extra: int) -> bytes:
    accumulator = M.x25crc(data)
    accumulator.accumulate(bytes([crc_extra]))
    return struct.pack("<H", accumulator.crc)


@st.composite
def reframed(draw: st.DrawFn, msg_class: type[M.MAVLink_message]) -> bytes:
    """A frame with a good CRC around any payload (0..255 bytes, so shorter and longer than the
    message) and any flags: what pymavlink still accepts, zero-extending or ignoring the excess."""
    payload = draw(st.binary(min_size=0, max_size=255) | st.binary(min_size=0, max_size=msg_class.unpacker.size))
    incompat = draw(st.sampled_from([0, 0, 0, M.MAVLINK_IFLAG_SIGNED, 2, 0x80]))
    header = struct.pack("<BBBBBBBHB", M.PROTOCOL_MARKER_V2, len(payload), incompat, draw(st.integers(0, 255)),
                         draw(st.integers(0, 255)), draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                         msg_class.id & 0xFFFF, msg_class.id >> 16)
    return header + payload + crc(header[1:] + payload, msg_class.crc_extra)


@st.composite
def damaged(draw: st.DrawFn, frame: bytes) -> bytes:
    """``frame`` truncated, bit-flipped, overwritten, extended (past any frame's length too) or prefixed."""
    how = draw(st.sampled_from(["keep", "truncate", "flip", "overwrite", "append", "prefix"]))
    if how == "truncate":
        return frame[:draw(st.integers(0, max(len(frame) - 1, 0)))]
    if how == "flip" and frame:
        bit = draw(st.integers(0, 8 * len(frame) - 1))
        return frame[:bit // 8] + bytes([frame[bit // 8] ^ (1 << bit % 8)]) + frame[bit // 8 + 1:]
    if how == "overwrite" and frame:
        at = draw(st.integers(0, len(frame) - 1))
        return frame[:at] + bytes([draw(st.integers(0, 255))]) + frame[at + 1:]
    if how == "append":
        return frame + draw(st.binary(min_size=1, max_size=8) | st.binary(min_size=256, max_size=300))
    if how == "prefix":
        return bytes([draw(st.integers(0, 255))]) + frame
    return frame


@st.composite
def received(draw: st.DrawFn) -> tuple[type[M.MAVLink_message], list[bytes]]:
    """What a ground station or fleet may find in its datagrams: good, damaged, signed, MAVLink 1,
    other messages, odd lengths and flags."""
    msg_class = draw(st.sampled_from(BATCH_MESSAGES))
    sources = []
    for _ in range(draw(st.integers(0, 12))):
        kind = draw(st.sampled_from(["this", "this", "v1", "signed", "other", "heartbeat", "reframed"]))
        spec = draw(SENDERS)
        if kind == "reframed":
            sources.append(draw(reframed(msg_class)))
            continue
        cls = {"other": draw(st.sampled_from(BATCH_MESSAGES)),
               "heartbeat": M.MAVLink_heartbeat_message}.get(kind, msg_class)
        if cls is M.MAVLink_heartbeat_message:
            msg = cls(2, 12, 0, 0, 4, 3)
        else:
            msg = pymavlink_message(cls, draw(rows_of(cls, 1))[0])
        if kind != "signed":
            spec = SenderSpec(spec.system, spec.component, spec.seq, None)
        elif spec.signing is None:
            spec = SenderSpec(spec.system, spec.component, spec.seq, (bytes(32), 0, 1, False))
        sources.append(msg.pack(spec.build(), force_mavlink1=kind == "v1"))
    return msg_class, [draw(damaged(frame)) for frame in sources]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(batch=received())
def test_unpack_frames_is_valid_exactly_where_pymavlink_yields_the_message(
        batch: tuple[type[M.MAVLink_message], list[bytes]]) -> None:
    msg_class, frames = batch
    assert_reads_like_pymavlink(msg_class, frames)


def test_unpack_frames_accepts_what_pymavlink_accepts_beyond_the_packers_output() -> None:
    """Zero-length and over-long payloads with good CRCs, and compat flags: pymavlink takes them."""
    spt = SPT(1, 2, 3, 1, 7, *range(11))
    payload = spt.unpacker.pack(1, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 7, 2, 3, 1)
    frames = []
    for body, compat in ((b"", 0), (payload + b"\x55" * 40, 0), (payload[:5], 0x81), (payload + bytes(202), 0)):
        header = struct.pack("<BBBBBBBHB", 0xFD, len(body), 0, compat, 9, 200, 190, SPT.id, 0)
        frames.append(header + body + crc(header[1:] + body, SPT.crc_extra))
    assert len(frames[3]) == 12 + 255
    frames.append(frames[3] + b"\x01")  # the longest frame there is, and one byte more: two datagrams' worth
    out = unpack_frames(SPT, frames)
    assert out.valid.tolist() == [True, True, True, True, False]
    assert out.fields[0].tolist() == [0.0] * 16
    assert out.fields[1, 4] == 7 and out.fields[1, 5] == 0.0 and out.fields[1, 15] == 10.0
    assert (out.src_system.tolist(), out.src_component.tolist(), out.seq.tolist()) == ([200] * 5, [190] * 5, [9] * 5)
    assert_reads_like_pymavlink(SPT, frames)


def test_pack_frames_refuses_what_pymavlink_refuses_and_leaves_the_senders_alone() -> None:
    ned = M.MAVLink_local_position_ned_message
    good = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    for column, value in ((1, FLT_MAX + FLT_HALF_ULP_AT_MAX), (4, -1e39), (0, -1.0), (0, 2.0 ** 32),
                          (0, float("nan")), (0, float("inf"))):
        bad = list(good)
        bad[column] = value
        with pytest.raises((OverflowError, ValueError, struct.error)):
            pymavlink_message(ned, tuple(bad)).pack(M.MAVLink(None))
        senders = [M.MAVLink(None, srcSystem=1, srcComponent=1), M.MAVLink(None, srcSystem=2, srcComponent=1)]
        senders[0].seq = 200
        with pytest.raises(BatchCodecError, match="row 1"):
            pack_frames(ned, senders, np.array([good, bad]))
        assert [m.seq for m in senders] == [200, 0]


def test_pack_frames_refuses_bad_senders_before_changing_any() -> None:
    ned = M.MAVLink_local_position_ned_message
    rows = np.zeros((2, 7))
    keyless = M.MAVLink(None, srcSystem=1, srcComponent=1)
    keyless.signing.sign_outgoing = True
    with pytest.raises(BatchCodecError, match="no key"):
        pack_frames(ned, [M.MAVLink(None, srcSystem=1, srcComponent=1), keyless], rows)
    with pytest.raises(BatchCodecError, match="outside 0..255"):
        pack_frames(ned, [M.MAVLink(None, srcSystem=1), M.MAVLink(None, srcSystem=256)], rows)


def test_batch_calls_refuse_other_messages_and_shapes() -> None:
    with pytest.raises(BatchCodecError, match="no batch path for 'HEARTBEAT'"):
        pack_frames(M.MAVLink_heartbeat_message, [], np.zeros((0, 6)))
    with pytest.raises(BatchCodecError, match="no batch path"):
        unpack_frames(M.MAVLink_heartbeat_message, [])
    with pytest.raises(BatchCodecError, match=r"rows must be \(1, 7\)"):
        pack_frames(M.MAVLink_attitude_message, [M.MAVLink(None)], np.zeros((1, 6)))


def test_crc_tables_match_pymavlink_at_every_length() -> None:
    """The table-driven CRC, every length the codec can meet (0..264 bytes), against pymavlink's."""
    rng = np.random.default_rng(19)
    width = batch_codec.HEADER_BYTES - 1 + batch_codec.MAX_PAYLOAD_BYTES
    counts = np.arange(width + 1)
    data = rng.integers(0, 256, size=(len(counts), width), dtype=np.uint8)
    data[np.arange(width) >= counts[:, None]] = 0
    got = batch_codec._crc_with_extra(data, counts, 143)
    expected = [struct.unpack("<H", crc(bytes(row[:count]), 143))[0] for row, count in zip(data, counts)]
    assert got.tolist() == expected
