"""The track filter's lag, measured: ``python -m tools.track_filter_lag`` prints the table that
:mod:`gcs.environment.track_filter` and the README quote.

A body at 5 m/s east turns 90° to the north, or stops, at t = 10 s; its reports come at 2 Hz
(ADS-B Out) and 5 Hz (a phone's FOLLOW_TARGET), with the reported velocity or without. For each
case: the largest position error of the filter's estimate at the report times after the
manoeuvre, and how long after it the error stays under 0.1 m.
"""
from __future__ import annotations

import argparse

import numpy as np

from gcs.environment.track_filter import AlphaBetaFilter

SPEED_MPS = 5.0
MANOEUVRE_S = 10.0
END_S = 40.0
SETTLED_M = 0.1


def _truth(t: float, manoeuvre: str) -> tuple[np.ndarray, np.ndarray]:
    if t < MANOEUVRE_S:
        return np.array([SPEED_MPS * t, 0.0, 0.0]), np.array([SPEED_MPS, 0.0, 0.0])
    corner = np.array([SPEED_MPS * MANOEUVRE_S, 0.0, 0.0])
    if manoeuvre == "stop":
        return corner, np.zeros(3)
    return corner + np.array([0.0, SPEED_MPS * (t - MANOEUVRE_S), 0.0]), np.array([0.0, SPEED_MPS, 0.0])


def lag(rate_hz: float, manoeuvre: str, *, with_velocity: bool) -> tuple[float, float]:
    """(largest error after the manoeuvre, m; time from the manoeuvre until it stays under 0.1 m, s)."""
    times = np.arange(0.0, END_S, 1.0 / rate_hz)
    pos, vel = _truth(times[0], manoeuvre)
    f = AlphaBetaFilter(times[0], pos, vel if with_velocity else None)
    errors = []
    for t in times[1:]:
        pos, vel = _truth(t, manoeuvre)
        f.update(t, pos, vel if with_velocity else None)
        errors.append((t, float(np.linalg.norm(f.pos_m - pos))))
    after = [(t, e) for t, e in errors if t >= MANOEUVRE_S]
    worst = max(e for _, e in after)
    unsettled = [t for t, e in after if e >= SETTLED_M]
    return worst, (max(unsettled) - MANOEUVRE_S + 1.0 / rate_hz) if unsettled else 0.0


def table() -> str:
    """The lag table, Markdown."""
    lines = ["| reports | manoeuvre | velocity in the report | largest error | within 0.1 m after |",
             "|---|---|---|---|---|"]
    for rate in (2.0, 5.0):
        for manoeuvre in ("turn 90°", "stop"):
            for with_velocity in (False, True):
                worst, settle = lag(rate, "stop" if manoeuvre == "stop" else "turn", with_velocity=with_velocity)
                lines.append(f"| {rate:g} Hz | {manoeuvre} at {SPEED_MPS:g} m/s | {'yes' if with_velocity else 'no'} "
                             f"| {worst:.2f} m | {settle:.1f} s |")
    return "\n".join(lines)


def main() -> None:
    argparse.ArgumentParser(prog="python -m tools.track_filter_lag", description=__doc__.split("\n\n")[0]).parse_args()
    print(table())


if __name__ == "__main__":
    main()
