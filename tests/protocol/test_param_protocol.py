import math
import struct
from typing import Any

import pytest

from protocol.dialect import mavlink
from protocol.link import Link
from protocol.param_protocol import (
    ParamEncoding,
    ParamTimeout,
    decode_param_id,
    decode_param_value,
    encode_param_id,
    encode_param_value,
    fetch_all_params,
    param_value_message,
    set_param,
)
from tests.protocol.helpers import VEHICLE_COMPONENT, VEHICLE_SYSTEM, OpenLink, link_pool

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
UINT8 = mavlink.MAV_PARAM_TYPE_UINT8
INT8 = mavlink.MAV_PARAM_TYPE_INT8
BYTEWISE = ParamEncoding.BYTEWISE
C_CAST = ParamEncoding.C_CAST
FAST_S = 0.1
TARGET: dict[str, Any] = dict(target_system=VEHICLE_SYSTEM, target_component=VEHICLE_COMPONENT)


def float_bits(value: float) -> int:
    return struct.unpack("<I", struct.pack("<f", value))[0]


class Responder:
    """A vehicle's parameter server on a real socket, built from the vehicle-side helpers."""

    MAX_SPEED_MPS = 20.0

    def __init__(self, *, drop_on_list: frozenset[int] = frozenset(), ignore_sets: int = 0) -> None:
        self.table: list[tuple[str, float, int]] = [
            ("MPC_XY_VEL_MAX", 12.0, REAL32),
            ("MAV_SYS_ID", 1, INT32),
            ("COM_RC_IN_MODE", -1, INT32),
            ("NAV_DLL_ACT", 2, INT32),
            ("FW_AIRSPD_TRIM", 15.5, REAL32),
            ("BIG_INT", 2**31 - 1, INT32),
            ("SIXTEEN_CHARS_ID", 0.25, REAL32),
        ]
        self.drop_on_list = set(drop_on_list)
        self.ignore_sets = ignore_sets
        self.list_requests = 0
        self.read_indices: list[int] = []
        self.sets: list[mavlink.MAVLink_message] = []
        self.link: Link | None = None

    def send_value(self, index: int) -> None:
        name, value, param_type = self.table[index]
        assert self.link is not None
        self.link.send(param_value_message(name, value, param_type=param_type, index=index, count=len(self.table)))

    def on_message(self, msg: mavlink.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self.list_requests += 1
            for index in range(len(self.table)):
                if index not in self.drop_on_list:
                    self.send_value(index)
            self.drop_on_list.clear()
        elif kind == "PARAM_REQUEST_READ":
            self.read_indices.append(msg.param_index)
            self.send_value(msg.param_index)
        elif kind == "PARAM_SET":
            self.sets.append(msg)
            if len(self.sets) <= self.ignore_sets:
                return
            name = decode_param_id(msg.param_id)
            for index, (known, _, param_type) in enumerate(self.table):
                if known == name:
                    value = decode_param_value(msg.param_value, msg.param_type)
                    if name == "MPC_XY_VEL_MAX":
                        value = min(value, self.MAX_SPEED_MPS)
                    self.table[index] = (name, value, param_type)
                    self.send_value(index)


async def start(open_: OpenLink, responder: Responder | None) -> Link:
    vehicle = await open_(
        "udpin:127.0.0.1:0",
        source_system=VEHICLE_SYSTEM,
        source_component=VEHICLE_COMPONENT,
        on_message=responder.on_message if responder else None,
    )
    if responder is not None:
        responder.link = vehicle
    return await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}")


async def test_fetch_all_params() -> None:
    responder = Responder()
    async with link_pool() as open_:
        gcs = await start(open_, responder)
        params = await fetch_all_params(gcs, **TARGET, timeout_s=FAST_S)
    assert params == {
        "MPC_XY_VEL_MAX": 12.0,
        "MAV_SYS_ID": 1.0,
        "COM_RC_IN_MODE": -1.0,
        "NAV_DLL_ACT": 2.0,
        "FW_AIRSPD_TRIM": 15.5,
        "BIG_INT": float(2**31 - 1),
        "SIXTEEN_CHARS_ID": 0.25,
    }
    assert list(params) == [name for name, _, _ in responder.table]
    assert responder.list_requests == 1 and responder.read_indices == []


async def test_missing_indices_are_re_requested() -> None:
    responder = Responder(drop_on_list=frozenset({1, 4}))
    async with link_pool() as open_:
        gcs = await start(open_, responder)
        params = await fetch_all_params(gcs, **TARGET, timeout_s=FAST_S)
    assert len(params) == len(responder.table)
    assert params["MAV_SYS_ID"] == 1.0 and params["FW_AIRSPD_TRIM"] == 15.5
    assert sorted(responder.read_indices) == [1, 4]
    assert responder.list_requests == 1


async def test_silent_vehicle_raises_param_timeout() -> None:
    async with link_pool() as open_:
        gcs = await start(open_, None)
        with pytest.raises(ParamTimeout, match="got none after 2 re-requests"):
            await fetch_all_params(gcs, **TARGET, timeout_s=0.05, retries=2)
        assert gcs.stats.tx_packets == 3  # the list request and two repeats


async def test_set_param_returns_the_echo() -> None:
    responder = Responder()
    async with link_pool() as open_:
        gcs = await start(open_, responder)
        assert await set_param(gcs, **TARGET, name="FW_AIRSPD_TRIM", value=17.25, timeout_s=FAST_S) == 17.25
        clamped = await set_param(gcs, **TARGET, name="MPC_XY_VEL_MAX", value=35.0, timeout_s=FAST_S)
        assert clamped == Responder.MAX_SPEED_MPS
        echoed = await set_param(gcs, **TARGET, name="NAV_DLL_ACT", value=-7, param_type=INT32, timeout_s=FAST_S)
        assert echoed == -7.0
        assert responder.table[3] == ("NAV_DLL_ACT", -7.0, INT32)
        sent = responder.sets[-1]
        assert sent.param_type == INT32
        assert float_bits(sent.param_value) == (-7) & 0xFFFFFFFF  # bytewise on the wire


async def test_set_param_retries_then_succeeds() -> None:
    responder = Responder(ignore_sets=2)
    async with link_pool() as open_:
        gcs = await start(open_, responder)
        assert await set_param(gcs, **TARGET, name="MAV_SYS_ID", value=3, param_type=INT32, timeout_s=FAST_S) == 3.0
    assert len(responder.sets) == 3


async def test_set_unknown_param_times_out() -> None:
    responder = Responder()
    async with link_pool() as open_:
        gcs = await start(open_, responder)
        with pytest.raises(ParamTimeout, match="NO_SUCH_PARAM"):
            await set_param(gcs, **TARGET, name="NO_SUCH_PARAM", value=1.0, timeout_s=0.05, retries=1)
    assert len(responder.sets) == 2


def test_param_id_encoding() -> None:
    assert encode_param_id("MPC_XY_VEL_MAX") == b"MPC_XY_VEL_MAX"
    assert encode_param_id("A" * 16) == b"A" * 16
    for bad in ("", "A" * 17, "VITESSE_MAX_É", "NUL\x00"):
        with pytest.raises(ValueError, match="1 to 16 ASCII"):
            encode_param_id(bad)
    assert decode_param_id(b"ABC\x00\x00\x00") == "ABC"
    assert decode_param_id("ABC\x00junk") == "ABC"
    assert decode_param_id("SIXTEEN_CHARS_ID") == "SIXTEEN_CHARS_ID"


def test_sixteen_character_ids_survive_the_wire() -> None:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = param_value_message("SIXTEEN_CHARS_ID", 1.0, param_type=REAL32, index=0, count=1).pack(mav)
    parser = mavlink.MAVLink(None)
    (msg,) = parser.parse_buffer(frame)
    assert decode_param_id(msg.param_id) == "SIXTEEN_CHARS_ID"


def test_bytewise_integers() -> None:
    assert encode_param_value(1, INT32, BYTEWISE) == struct.unpack("<f", b"\x01\x00\x00\x00")[0]
    assert math.isnan(encode_param_value(-1, INT32, BYTEWISE))
    assert decode_param_value(encode_param_value(-1, INT32, BYTEWISE), INT32, BYTEWISE) == -1.0
    assert float_bits(encode_param_value(255, UINT8, BYTEWISE)) == 0xFF
    minus_one_int8 = encode_param_value(-1, INT8, BYTEWISE)
    assert float_bits(minus_one_int8) == 0xFF  # low byte only, zero padded
    assert decode_param_value(minus_one_int8, INT8, BYTEWISE) == -1.0
    assert decode_param_value(minus_one_int8, UINT8, BYTEWISE) == 255.0
    for value in (0, 7, 20000, 10**7, -(2**31), 2**31 - 1):
        assert decode_param_value(encode_param_value(value, INT32, BYTEWISE), INT32, BYTEWISE) == value


def test_c_cast_integers_and_reals() -> None:
    assert encode_param_value(20000, INT32, C_CAST) == 20000.0
    assert decode_param_value(20000.0, INT32, C_CAST) == 20000.0
    assert encode_param_value(0.1, REAL32) == 0.1
    assert decode_param_value(0.5, REAL32, BYTEWISE) == decode_param_value(0.5, REAL32, C_CAST) == 0.5


def test_values_that_cannot_be_carried_are_rejected() -> None:
    with pytest.raises(ValueError, match="out of range for MAV_PARAM_TYPE_UINT8"):
        encode_param_value(256, UINT8)
    with pytest.raises(ValueError, match="whole number"):
        encode_param_value(1.5, INT32)
    with pytest.raises(ValueError, match="whole number"):
        encode_param_value(math.nan, INT32)
    with pytest.raises(ValueError, match="MAV_PARAM_TYPE_REAL64"):
        encode_param_value(1.0, mavlink.MAV_PARAM_TYPE_REAL64)
    with pytest.raises(ValueError, match="NaN"):
        encode_param_value(-5_000_000, INT32, BYTEWISE)  # its bytes are a signalling NaN
    assert encode_param_value(-5_000_000, INT32, C_CAST) == -5e6
