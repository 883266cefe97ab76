"""The vehicle side of the parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and
PARAM_SET answered from the autopilot's :class:`sitl_sim.param_table.ParameterTable`.

Integers ride in PARAM_VALUE's float as the family does it (its
:attr:`protocol.autopilot_family.AutopilotFamily.param_encoding`). A read or set of a
parameter the vehicle lacks is answered as the family answers it: PX4 (main) with PARAM_ERROR
MAV_PARAM_ERROR_DOES_NOT_EXIST, ArduPilot not at all (both measured on the real SITLs).
"""
from __future__ import annotations

from collections.abc import Callable

from protocol.dialect import mavlink as M
from protocol.param_protocol import ParamEncoding, decode_param_id, decode_param_value, param_value_message
from sitl_sim.param_table import ParameterTable, ParamRejected


class ParamServer:
    """Answers one vehicle's parameter requests; each method returns the PARAM_VALUE(s) to send.

    Args:
        table: the vehicle's parameters.
        encoding: how its PARAM_VALUE carries integers.
        warn: tells the ground station at once why a PARAM_SET was refused.
        unknown_error: answer a read or set of an unknown parameter with PARAM_ERROR (else: nothing).

    :attr:`validate` (set by the fleet) may refuse a value for a cross-parameter reason (gains
    the physics rate cannot follow) by raising ParamRejected.
    """

    def __init__(self, *, table: ParameterTable, encoding: ParamEncoding, warn: Callable[[str], None],
                 unknown_error: bool) -> None:
        self.table = table
        self.encoding = encoding
        self.warn = warn
        self.unknown_error = unknown_error
        self.validate: Callable[[str, float], None] | None = None

    def value_message(self, name: str) -> M.MAVLink_message:
        """PARAM_VALUE of parameter ``name``."""
        table = self.table
        return param_value_message(name, table[name], param_type=table.spec(name).param_type, index=table.index(name),
                                   count=len(table), encoding=self.encoding)

    def all_values(self) -> list[M.MAVLink_message]:
        """PARAM_REQUEST_LIST: every parameter's PARAM_VALUE, in index order."""
        return [self.value_message(name) for name in self.table.names()]

    def read(self, msg: M.MAVLink_message) -> M.MAVLink_message | None:
        """PARAM_REQUEST_READ by index (>= 0) or name: its PARAM_VALUE, or for an unknown one
        the family's answer (:meth:`unknown`)."""
        table = self.table
        if msg.param_index >= 0:
            if msg.param_index < len(table):
                return self.value_message(table.name_at(msg.param_index))
            return self.unknown(msg, msg.param_index)
        name = decode_param_id(msg.param_id)
        return self.value_message(name) if name in table else self.unknown(msg, -1)

    def set(self, msg: M.MAVLink_message) -> M.MAVLink_message | None:
        """PARAM_SET: set the value and return the PARAM_VALUE now held (the old value if refused,
        after a warning); for an unknown name the family's answer (:meth:`unknown`)."""
        name = decode_param_id(msg.param_id)
        table = self.table
        if name not in table:
            return self.unknown(msg, -1)
        try:
            table.set(name, decode_param_value(msg.param_value, table.spec(name).param_type, self.encoding),
                      validate=self.validate)
        except ParamRejected as exc:
            self.warn(f"Param rejected: {exc}")
        return self.value_message(name)

    def unknown(self, msg: M.MAVLink_message, index: int) -> M.MAVLink_message | None:
        """PARAM_ERROR DOES_NOT_EXIST back to the asker of ``msg`` (index -1: asked by name), or None
        where the family leaves it unanswered."""
        if not self.unknown_error:
            return None
        return M.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                             decode_param_id(msg.param_id).encode("ascii", "replace")[:16],
                                             max(-1, min(index, 32767)), M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
