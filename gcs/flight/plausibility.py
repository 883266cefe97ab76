"""What no vehicle can report: the bounds a vehicle's telemetry is checked against before it is used.

A ground station without MAVLink signing cannot tell who sent a packet (source binding in
:mod:`protocol.link` keeps out senders on other addresses). What it can refuse is what no
multirotor produces: a position or velocity beyond any flight, a position further from the last
one than the vehicle could have flown in between, a clock that runs backwards with no reboot
behind it. Each bound is stated here, next to the reasoning.

Evidence, not a lock. A real vehicle does jump now and then: an estimator reset or a GPS glitch
moves its position at once, a reboot restarts its clock. Rejecting every report that disagrees
with the last accepted one would then lock the real vehicle out for good, so a report that
breaks a rule is still taken when the vehicle keeps to it: :data:`EVIDENCE_REPORTS` reports in
a row, each newer than the one before and reachable from it, start a new track. Identical
copies of one packet (a flood) are not newer, so they never add up to evidence.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

MAX_LOCAL_HORIZONTAL_M = 100_000.0
"""Largest north or east distance from the vehicle's local origin, m. The EKF origin is set
where the vehicle first has GPS, and no multirotor's battery carries it more than a few tens of
kilometres; a local position 100 km out is no multirotor's."""

MAX_LOCAL_VERTICAL_M = 20_000.0
"""Largest height above or below the local origin, m: no multirotor flies 20 km up (the air
there is a fourteenth as dense as at sea level) and none goes below the ground it started from
by more than a mine shaft."""

MAX_SPEED_MPS = 150.0
"""Largest speed, m/s: the fastest quadrotors measured fly about 130 m/s (480 km/h); the
formation's vehicles fly a few metres a second."""

JUMP_MARGIN_M = 50.0
"""How far, m, a report may be from the last one beyond ``MAX_SPEED_MPS`` times the time
between them: an EKF reset or a GPS glitch moves a real estimate by metres to tens of metres at
once, and a 20 ms report interval allows only 3 m of flight."""

_MAX_SPEED_SQUARED = MAX_SPEED_MPS ** 2

MAX_TILT_RAD = math.pi
"""Roll and pitch are angles: beyond ±π they are no attitude."""

REORDER_TOLERANCE_S = 5.0
"""How much older, s of the vehicle's clock, a report may be than the newest: a packet the
network reordered or delayed is milliseconds old, a stream the autopilot sends late (its
time stamps taken when it was computed) a few hundred. Older is a clock running backwards."""

EVIDENCE_REPORTS = 10
"""Reports in a row, each newer and reachable from the one before, that make a reboot or a
reset evident: a fraction of a second at the 20-50 Hz of a real vehicle's telemetry."""


Vector = tuple[float, float, float]


@dataclass(slots=True)
class _Track:
    """The newest of a run of reports that broke a rule but agree among themselves."""

    time_s: float
    pos_ned_m: Vector | None
    count: int


def position_bound_problem(pos_ned_m: Vector, vel_ned_mps: Vector) -> str | None:
    """Why a LOCAL_POSITION_NED cannot be a multirotor's, or None: not finite, or beyond the bounds above."""
    north, east, down = pos_ned_m
    vn, ve, vd = vel_ned_mps
    if (abs(north) <= MAX_LOCAL_HORIZONTAL_M and abs(east) <= MAX_LOCAL_HORIZONTAL_M
            and abs(down) <= MAX_LOCAL_VERTICAL_M and vn * vn + ve * ve + vd * vd <= _MAX_SPEED_SQUARED):
        return None  # the common case, in a few comparisons (NaN fails them all, and is told below)
    values = (*pos_ned_m, *vel_ned_mps)
    if not all(map(math.isfinite, values)):
        return "position or velocity not finite"
    if max(abs(north), abs(east)) > MAX_LOCAL_HORIZONTAL_M or abs(down) > MAX_LOCAL_VERTICAL_M:
        return (f"position ({north:.6g}, {east:.6g}, {down:.6g}) m beyond {MAX_LOCAL_HORIZONTAL_M:g} m "
                f"(horizontal) or {MAX_LOCAL_VERTICAL_M:g} m (vertical) of its origin")
    speed = math.hypot(*vel_ned_mps)
    if speed > MAX_SPEED_MPS:
        return f"speed {speed:.6g} m/s beyond {MAX_SPEED_MPS:g} m/s"
    return None


def attitude_problem(roll_rad: float, pitch_rad: float) -> str | None:
    """Why an ATTITUDE cannot be, or None: not finite or beyond ±π."""
    if not (math.isfinite(roll_rad) and math.isfinite(pitch_rad)):
        return "attitude not finite"
    if max(abs(roll_rad), abs(pitch_rad)) > MAX_TILT_RAD:
        return f"roll {roll_rad:.6g} or pitch {pitch_rad:.6g} rad beyond ±π"
    return None


def reachable_m(dt_s: float) -> float:
    """How far, m, a vehicle can have moved in ``dt_s`` of its time (see :data:`JUMP_MARGIN_M`)."""
    return JUMP_MARGIN_M + MAX_SPEED_MPS * max(dt_s, 0.0)


class ClockCheck:
    """A vehicle's clock may not run backwards beyond :data:`REORDER_TOLERANCE_S` unless it keeps
    to the earlier time (a reboot): see the module docstring."""

    __slots__ = ("_track",)

    def __init__(self) -> None:
        self._track: _Track | None = None

    def problem(self, time_s: float, newest_s: float | None) -> str | None:
        """Why a report at vehicle time ``time_s`` is refused when the newest accepted is ``newest_s``;
        None to take it. A None after refusals means the reboot is evident: restart the clock."""
        if newest_s is None or time_s >= newest_s - REORDER_TOLERANCE_S:
            if self._track is not None:
                self._track = None
            return None
        track = self._track
        if track is not None and track.time_s < time_s <= track.time_s + REORDER_TOLERANCE_S:
            track.time_s = time_s
            track.count += 1
            if track.count >= EVIDENCE_REPORTS:
                self._track = None
                return None
        else:
            self._track = _Track(time_s, None, 1)
        return f"time {time_s:.3f} s is {newest_s - time_s:.3f} s before the vehicle's newest, with no reboot evident"


class PositionCheck:
    """Successive positions must be reachable from each other at :data:`MAX_SPEED_MPS`, or keep
    to a new track (a reset): see the module docstring. Plain floats: it runs on every position report."""

    __slots__ = ("_last", "_track")

    def __init__(self) -> None:
        self._last: tuple[float, Vector] | None = None
        self._track: _Track | None = None

    def problem(self, time_s: float, pos_ned_m: Vector) -> str | None:
        """Why the position ``pos_ned_m`` (m, local NED) at vehicle time ``time_s`` is refused; None
        to take it (it becomes the one the next is checked against)."""
        last = self._last
        if last is None:
            self._accept(time_s, pos_ned_m)
            return None
        jump_m = math.dist(pos_ned_m, last[1])
        if jump_m <= JUMP_MARGIN_M or jump_m <= reachable_m(time_s - last[0]):
            if time_s >= last[0]:  # a reordered older report is taken, but the next is checked against the newest
                self._accept(time_s, pos_ned_m)
            return None
        track = self._track
        if (track is not None and track.pos_ned_m is not None and time_s > track.time_s
                and math.dist(pos_ned_m, track.pos_ned_m) <= reachable_m(time_s - track.time_s)):
            track.time_s, track.pos_ned_m = time_s, pos_ned_m
            track.count += 1
            if track.count >= EVIDENCE_REPORTS:
                self._accept(time_s, pos_ned_m)
                return None
        else:
            self._track = _Track(time_s, pos_ned_m, 1)
        return (f"position moved {jump_m:.6g} m in {time_s - last[0]:.3f} s, beyond the "
                f"{reachable_m(time_s - last[0]):.6g} m it could fly")

    def restart(self) -> None:
        """Forget the last position (the vehicle rebooted: the next one is checked against nothing)."""
        self._last = None
        self._track = None

    def _accept(self, time_s: float, pos_ned_m: Vector) -> None:
        self._last = (time_s, pos_ned_m)
        self._track = None
