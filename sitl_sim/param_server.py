"""The vehicle side of the parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and
PARAM_SET answered from the autopilot's :class:`sitl_sim.param_table.ParameterTable`.

Integers ride in PARAM_VALUE's float as the family does it (its
:attr:`protocol.autopilot_family.AutopilotFamily.param_encoding`).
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

    :attr:`validate` (set by the fleet) may refuse a value for a cross-parameter reason (gains
    the physics rate cannot follow) by raising ParamRejected.
    """

    def __init__(self, *, table: ParameterTable, encoding: ParamEncoding, warn: Callable[[str], None]) -> None:
        self.table = table
        self.encoding = encoding
        self.warn = warn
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
        """PARAM_REQUEST_READ by index (>= 0) or name; None for an unknown one."""
        table = self.table
        if msg.param_index >= 0:
            return self.value_message(table.name_at(msg.param_index)) if msg.param_index < len(table) else None
        name = decode_param_id(msg.param_id)
        return self.value_message(name) if name in table else None

    def set(self, msg: M.MAVLink_message) -> M.MAVLink_message | None:
        """PARAM_SET: set the value and return the PARAM_VALUE now held (the old value if refused,
        after a warning); None for an unknown name."""
        name = decode_param_id(msg.param_id)
        table = self.table
        try:
            value = decode_param_value(msg.param_value, table.spec(name).param_type, self.encoding) \
                if name in table else float(msg.param_value)
            table.set(name, value, validate=self.validate)
        except ParamRejected as exc:
            self.warn(f"Param rejected: {exc}")
            if name not in table:
                return None
        return self.value_message(name)
