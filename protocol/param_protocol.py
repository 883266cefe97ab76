"""The MAVLink parameter protocol, both sides.

Names: ``param_id`` is 16 ASCII characters, NUL padded (no NUL when exactly 16). pymavlink
wants ``bytes`` when building messages and has given ``str`` or ``bytes`` back depending on
its version; :func:`encode_param_id` / :func:`decode_param_id` handle both.

Values travel in a float32 field, typed by ``param_type`` (MAV_PARAM_TYPE). Integers are
carried one of two ways, which the vehicle advertises in AUTOPILOT_VERSION.capabilities:

- BYTEWISE (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; PX4, and what the spec
  describes): the integer's bytes, little-endian and zero padded, reinterpreted as the float.
- C_CAST (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST; ArduPilot): the integer converted to
  float, exact only up to 2**24.

Only the 8-, 16- and 32-bit integer types and REAL32 fit in the float field.

GCS side: :func:`fetch_all_params` and :func:`set_param`. Vehicle side:
:func:`param_value_message` builds the PARAM_VALUE replies, :func:`decode_param_value`
reads PARAM_SET values.
"""
from __future__ import annotations

import enum
import math
import struct
from typing import cast

from protocol.dialect import mavlink
from protocol.link import Link, LinkTimeout, Message, Predicate

PARAM_ID_LEN = 16


class ParamEncoding(enum.Enum):
    """How integer parameters are carried in the float ``param_value``."""

    BYTEWISE = "bytewise"
    C_CAST = "c_cast"


DEFAULT_PARAM_ENCODING = ParamEncoding.BYTEWISE
DEFAULT_TIMEOUT_S = 1.0
"""Wait for a reply, or between two PARAM_VALUEs of a list."""
DEFAULT_RETRIES = 3
"""Re-requests after a timeout without progress."""

_PARAM_VALUE_ID = mavlink.MAVLINK_MSG_ID_PARAM_VALUE
_INT_FORMATS: dict[int, str] = {
    mavlink.MAV_PARAM_TYPE_UINT8: "B",
    mavlink.MAV_PARAM_TYPE_INT8: "b",
    mavlink.MAV_PARAM_TYPE_UINT16: "H",
    mavlink.MAV_PARAM_TYPE_INT16: "h",
    mavlink.MAV_PARAM_TYPE_UINT32: "I",
    mavlink.MAV_PARAM_TYPE_INT32: "i",
}


class ParamError(Exception):
    """Base class of the parameter protocol errors."""


class ParamTimeout(ParamError, TimeoutError):
    """The vehicle did not answer (or not completely) after all retries."""


def encode_param_id(name: str) -> bytes:
    """``param_id`` bytes for a name (1 to 16 ASCII characters); pymavlink pads them."""
    if not 1 <= len(name) <= PARAM_ID_LEN or not name.isascii() or "\x00" in name:
        raise ValueError(f"parameter name {name!r} must be 1 to {PARAM_ID_LEN} ASCII characters")
    return name.encode("ascii")


def decode_param_id(raw: str | bytes) -> str:
    """Name from a received ``param_id``, given as str or bytes, up to the first NUL."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def _type_name(param_type: int) -> str:
    entry = mavlink.enums["MAV_PARAM_TYPE"].get(param_type)
    return entry.name if entry is not None else f"MAV_PARAM_TYPE({param_type})"


def encode_param_value(value: float, param_type: int, encoding: ParamEncoding = DEFAULT_PARAM_ENCODING) -> float:
    """The float to put in ``param_value`` for ``value`` of ``param_type``.

    Raises ValueError if the value does not fit the type, or (BYTEWISE) if its bytes form
    a signalling NaN, which the float field cannot carry through Python unchanged.
    """
    if param_type == mavlink.MAV_PARAM_TYPE_REAL32:
        return float(value)
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        raise ValueError(f"{_type_name(param_type)} cannot be carried in PARAM_VALUE's float field")
    if not math.isfinite(value) or int(value) != value:
        raise ValueError(f"{_type_name(param_type)} parameter needs a whole number, got {value!r}")
    number = int(value)
    try:
        raw = struct.pack("<" + fmt, number)
    except struct.error:
        raise ValueError(f"{number} is out of range for {_type_name(param_type)}") from None
    if encoding is ParamEncoding.C_CAST:
        return float(number)
    wire: float = struct.unpack("<f", raw.ljust(4, b"\x00"))[0]
    if struct.pack("<f", wire) != raw.ljust(4, b"\x00"):
        raise ValueError(f"{number} ({_type_name(param_type)}) cannot be sent bytewise: its bytes are a float NaN")
    return wire


def decode_param_value(wire: float, param_type: int, encoding: ParamEncoding = DEFAULT_PARAM_ENCODING) -> float:
    """The value carried by ``param_value`` (inverse of :func:`encode_param_value`).

    Types other than the 8/16/32-bit integers are returned as they are.
    """
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None or encoding is ParamEncoding.C_CAST:
        return wire
    raw = struct.pack("<f", wire)[: struct.calcsize(fmt)]
    return float(struct.unpack("<" + fmt, raw)[0])


def param_value_message(
    name: str,
    value: float,
    *,
    param_type: int,
    index: int,
    count: int,
    encoding: ParamEncoding = DEFAULT_PARAM_ENCODING,
) -> Message:
    """A PARAM_VALUE for the vehicle side (``index`` 65535 for a value not sent by index)."""
    return mavlink.MAVLink_param_value_message(
        encode_param_id(name), encode_param_value(value, param_type, encoding), param_type, count, index
    )


def _from_target(target_system: int, target_component: int) -> Predicate:
    def is_param_value(msg: Message) -> bool:
        header = msg.get_header()
        return (
            header.msgId == _PARAM_VALUE_ID
            and header.srcSystem == target_system
            and (target_component == 0 or header.srcComponent == target_component)
        )

    return is_param_value


async def fetch_all_params(
    link: Link,
    *,
    target_system: int,
    target_component: int,
    encoding: ParamEncoding = DEFAULT_PARAM_ENCODING,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
) -> dict[str, float]:
    """All parameters of a component, by name, in index order.

    Sends PARAM_REQUEST_LIST and collects PARAM_VALUE by index until ``param_count`` are
    in. After ``timeout_s`` without a new one it re-requests: the list again if nothing came,
    else each missing index with PARAM_REQUEST_READ; ``retries`` such rounds in a row
    without progress raise ParamTimeout.
    """
    names: dict[int, str] = {}
    values: dict[str, float] = {}
    count: int | None = None
    idle_rounds = 0
    target = f"{target_system}/{target_component}"
    with link.subscribe(_from_target(target_system, target_component)) as replies:
        link.send(mavlink.MAVLink_param_request_list_message(target_system, target_component))
        while count is None or len(names) < count:
            try:
                msg = cast(mavlink.MAVLink_param_value_message, await replies.get(timeout_s))
            except LinkTimeout:
                if idle_rounds == retries:
                    got = f"{len(names)} of {count}" if count is not None else "none"
                    raise ParamTimeout(f"parameters of {target}: got {got} after {retries} re-requests") from None
                idle_rounds += 1
                if count is None:
                    link.send(mavlink.MAVLink_param_request_list_message(target_system, target_component))
                else:
                    for index in range(count):
                        if index not in names:
                            link.send(
                                mavlink.MAVLink_param_request_read_message(target_system, target_component, b"", index)
                            )
                continue
            name = decode_param_id(msg.param_id)
            values[name] = decode_param_value(msg.param_value, msg.param_type, encoding)
            count = msg.param_count
            if msg.param_index < count and msg.param_index not in names:
                names[msg.param_index] = name
                idle_rounds = 0
    return {names[index]: values[names[index]] for index in sorted(names) if index < count}


async def set_param(
    link: Link,
    *,
    target_system: int,
    target_component: int,
    name: str,
    value: float,
    param_type: int = mavlink.MAV_PARAM_TYPE_REAL32,
    encoding: ParamEncoding = DEFAULT_PARAM_ENCODING,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
) -> float:
    """Set a parameter with PARAM_SET and return the value the vehicle echoes.

    The echo is the vehicle's current value: a vehicle that refuses or clamps the new value
    says so by echoing another one, so compare it with ``value``. Resends ``retries`` times
    on timeout, then raises ParamTimeout (vehicles also stay silent for unknown names).
    """
    param_id = encode_param_id(name)
    wire = encode_param_value(value, param_type, encoding)
    is_value = _from_target(target_system, target_component)
    with link.subscribe(lambda msg: is_value(msg) and decode_param_id(msg.param_id) == name) as echoes:
        for _ in range(retries + 1):
            link.send(mavlink.MAVLink_param_set_message(target_system, target_component, param_id, wire, param_type))
            try:
                echo = cast(mavlink.MAVLink_param_value_message, await echoes.get(timeout_s))
            except LinkTimeout:
                continue
            return decode_param_value(echo.param_value, echo.param_type, encoding)
    raise ParamTimeout(
        f"PARAM_SET {name} on {target_system}/{target_component}: no PARAM_VALUE after {retries + 1} attempts"
    )
