"""How the report writes a measured number: distances, times, and "never" or "–" for none."""
from __future__ import annotations

import math


def fmt_m(value: float | None, digits: int = 2) -> str:
    """A distance (m) to ``digits`` decimals; "–" for none or a non-finite one."""
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def fmt_s(value: float | None) -> str:
    """A time as "206 s"; "never" for none."""
    return "never" if value is None else f"{value:.0f} s"


def fmt_at(value: float | None) -> str:
    """A time as "at 206 s"; "never" for none."""
    return "never" if value is None else f"at {value:.0f} s"


def fmt_t(value: float | None) -> str:
    """A time as a bare "206" (a table cell in s); "never" for none."""
    return "never" if value is None else f"{value:.0f}"
