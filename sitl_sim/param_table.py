"""An autopilot's parameter table: names, values, types and bounds (PARAM_* protocol).

Values are stored as the float the MAVLink PARAM_VALUE carries; integer parameters (INT8,
INT16, INT32, the types the firmware gives them) hold whole numbers. A set outside its bounds is refused and the old value kept.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from protocol.dialect import mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
INTEGER_TYPES = frozenset({INT8, INT16, INT32})


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its name (≤ 16 chars), default, bounds, MAV_PARAM_TYPE and meaning."""

    name: str
    default: float
    minimum: float
    maximum: float
    param_type: int = REAL32
    doc: str = ""


class ParamRejected(ValueError):
    """A PARAM_SET the vehicle refuses (unknown name, non-finite or out of bounds)."""


class ParameterTable:
    """Ordered parameters with change callbacks; ``index`` order is the PARAM_VALUE order."""

    def __init__(self, specs: Iterable[ParamSpec]) -> None:
        self._specs = {spec.name: spec for spec in specs}
        for name in self._specs:
            if len(name) > 16:
                raise ValueError(f"parameter name {name!r} is longer than 16 characters")
        self._names = list(self._specs)
        self._values = {name: float(spec.default) for name, spec in self._specs.items()}
        self._listeners: list[Callable[[str, float], None]] = []

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> list[str]:
        return list(self._names)

    def index(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str:
        return self._names[index]

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def on_change(self, listener: Callable[[str, float], None]) -> None:
        """Call ``listener(name, value)`` after every accepted set."""
        self._listeners.append(listener)

    def set(self, name: str, value: float, *, validate: Callable[[str, float], None] | None = None) -> float:
        """Set ``name`` and return the stored value; raises :class:`ParamRejected`.

        ``validate`` may raise ParamRejected for a cross-parameter rule (e.g. a gain the
        physics rate cannot follow).
        """
        spec = self._specs.get(name)
        if spec is None:
            raise ParamRejected(f"unknown parameter {name!r}")
        if not math.isfinite(value):
            raise ParamRejected(f"{name}: value must be finite, got {value!r}")
        if spec.param_type in INTEGER_TYPES:
            value = float(round(value))
        if not spec.minimum <= value <= spec.maximum:
            raise ParamRejected(f"{name}: {value:g} outside [{spec.minimum:g}, {spec.maximum:g}]")
        if validate is not None:
            validate(name, value)
        self._values[name] = value
        for listener in self._listeners:
            listener(name, value)
        return value
