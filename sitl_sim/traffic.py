"""The simulated live world: scripted traffic and a scripted target, as the reports their senders make.

A :class:`ScriptedSender` plays one motion script (``position_m(t)``, ``velocity_mps(t)`` in the
fleet frame, ENU, m and m/s; t the world's time, s, whose zero is the formation's start, the time
origin of a scenario's target and obstacles) and reports at ``rate_hz`` on a fixed grid, t = k /
rate_hz for k = 0, 1, ..., except in its silences (sim-time windows [start, end) in which it
sends nothing). :class:`WorldSchedule` says which reports are due at a time: a report is due
at the first time at or after its grid point, carries the position and velocity of that time (so
it matches the script at the moment it is sent), and a late call sends the newest one, never a
burst of missed ones. Reports are :class:`protocol.track_report.TrackReport`, the one format the
ground station decodes.

:class:`AdsbRelay` is what one vehicle's autopilot does with the ADS-B reports its receiver
hears, as its family does (:class:`protocol.autopilot_family.AdsbForwarding`): PX4 forwards each
one as it arrives; ArduCopter keeps each aircraft's newest report for 5 s and sends its list in
passes that start at most once a second.

Pure: no I/O, no clock of its own; the fleet (:mod:`sitl_sim.fleet`) and the live-target process
(:mod:`sitl_sim.live_target`) send what this says, on their clocks.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from protocol.autopilot_family import AdsbForwarding
from protocol.frames import GeoPoint
from protocol.track_report import SOURCE_ADSB, SOURCES, TrackReport

ICAO_ADDRESS_MAX = 0xFFFFFF  # ICAO 24-bit aircraft address
# A call this close before a grid point counts as at it: tick times are sums of floats.
DUE_TOLERANCE_S = 1e-6


class TrafficError(ValueError):
    """A sender cannot be set up as given (a rate, a silence, an identity); the message is one line."""


class Motion(Protocol):
    """Where a sender is: the target models of :mod:`gcs.formation.targets` have this shape."""

    def position_m(self, t_s: float) -> np.ndarray:
        """Position (3,) in the fleet frame (ENU), m."""
        ...

    def velocity_mps(self, t_s: float) -> np.ndarray:
        """Velocity (3,) in the fleet frame (ENU), m/s."""
        ...


@dataclass(frozen=True, kw_only=True, eq=False)
class ScriptedSender:
    """One scripted sender of the live world.

    Attributes:
        source: what it sends, one of :data:`SOURCES`: ADSB_VEHICLE (forwarded by the vehicles'
            ADS-B receivers), FOLLOW_TARGET or GLOBAL_POSITION_INT (from its own system id).
        ident: its ICAO address (ADS-B) or MAVLink system id.
        script: its motion, world time -> fleet frame.
        rate_hz: how often it reports.
        silences_s: [start, end) windows of world time in which it sends nothing, s.
        callsign: ADS-B callsign (at most 8 characters).
    """

    source: str
    ident: int
    script: Motion
    rate_hz: float
    silences_s: tuple[tuple[float, float], ...] = ()
    callsign: str = ""

    def __post_init__(self) -> None:
        name = f"{self.source} sender {self.ident}"
        if self.source not in SOURCES:
            raise TrafficError(f"unknown source {self.source!r}; expected one of {', '.join(SOURCES)}")
        low, top = (0, ICAO_ADDRESS_MAX) if self.source == SOURCE_ADSB else (1, 255)
        if not low <= self.ident <= top:
            raise TrafficError(f"{name}: its {'ICAO address' if top > 255 else 'system id'} must lie in {low}..{top}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise TrafficError(f"{name}: rate_hz must be a positive number, got {self.rate_hz!r}")
        for start, end in self.silences_s:
            if not (math.isfinite(start) and start < end):
                raise TrafficError(f"{name}: a silence must run from a finite start to a later end, got "
                                   f"[{start!r}, {end!r})")
        if len(self.callsign) > 8 or not self.callsign.isascii():
            raise TrafficError(f"{name}: the callsign must be at most 8 ASCII characters, got {self.callsign!r}")

    @property
    def label(self) -> str:
        """How logs name it: ``adsb 0xC0FFEE (CALLSIGN)`` or ``follow-target sysid 200``."""
        if self.source == SOURCE_ADSB:
            return f"adsb {self.ident:#08x}" + (f" ({self.callsign})" if self.callsign else "")
        return f"{self.source} sysid {self.ident}"

    def silent(self, t_s: float) -> bool:
        """Whether it is silent at world time ``t_s``."""
        return any(start <= t_s < end for start, end in self.silences_s)

    def report_at(self, t_s: float, origin: GeoPoint, *, sample_time_s: float | None) -> TrackReport:
        """Its report of world time ``t_s``: where the script has it then, in WGS-84 (altitude AMSL: the
        origin's plus the script's height), its velocity in NED; ``sample_time_s`` is the sender's own
        clock (None for ADS-B, which has none)."""
        return TrackReport.from_enu(source=self.source, ident=self.ident, pos_enu_m=self.script.position_m(t_s),
                                    vel_enu_mps=self.script.velocity_mps(t_s), origin=origin,
                                    sample_time_s=None if self.source == SOURCE_ADSB else sample_time_s,
                                    callsign=self.callsign)


@dataclass(frozen=True)
class Due:
    """One report due now, with the sender that makes it."""

    sender: ScriptedSender
    report: TrackReport


class WorldSchedule:
    """When each sender reports: on its own grid of world time, skipping its silences.

    Args:
        senders: the live world's senders.
        origin: the fleet frame's geodetic origin.
    """

    def __init__(self, senders: Sequence[ScriptedSender], origin: GeoPoint) -> None:
        self.senders = tuple(senders)
        self.origin = origin
        self._next_k = [0] * len(self.senders)  # the grid point each sender reports next
        self.sent = [0] * len(self.senders)

    def due(self, t_s: float, *, sample_time_s: float | None = None) -> list[Due]:
        """The reports due at world time ``t_s`` (non-decreasing from call to call), each of the time
        ``t_s`` itself; ``sample_time_s`` is the senders' clock then (default: ``t_s``).

        A sender due at a grid point inside one of its silences sends nothing for it. Before t = 0
        nothing is due.
        """
        if t_s < -DUE_TOLERANCE_S:
            return []
        clock = t_s if sample_time_s is None else sample_time_s
        out = []
        for i, sender in enumerate(self.senders):
            k = self._next_k[i]
            if t_s * sender.rate_hz < k - DUE_TOLERANCE_S * sender.rate_hz:
                continue
            # The newest grid point reached; the ones a late call missed are skipped, not sent in a burst.
            self._next_k[i] = math.floor(t_s * sender.rate_hz + DUE_TOLERANCE_S * sender.rate_hz) + 1
            if sender.silent(t_s + DUE_TOLERANCE_S):  # a tick at 1.9999999 s is the one at 2 s
                continue
            out.append(Due(sender, sender.report_at(t_s, self.origin, sample_time_s=clock)))
            self.sent[i] += 1
        return out


@dataclass
class AdsbRelay:
    """What one vehicle's autopilot forwards of the ADS-B reports its receiver hears (its family's way).

    Call :meth:`heard` with each report as the receiver gets it. A family that forwards as it hears
    (PX4) sends :meth:`fresh`; a streaming one (ArduCopter) sends :meth:`next_report` each time its
    ADSB_VEHICLE stream is due, as AP_ADSB's ``send_adsb_vehicle`` does: one aircraft per message,
    a new pass over the list at most every ``pass_interval_s`` (counted, as there, from a pass start
    of 0 s, so the first pass after boot is followed at once by a second).
    """

    forwarding: AdsbForwarding
    _fresh: list[TrackReport] = field(default_factory=list)
    _aircraft: dict[int, tuple[TrackReport, float]] = field(default_factory=dict)  # ICAO -> (report, heard at)
    _send_index: int = 0
    _pass_start_s: float = 0.0

    def heard(self, reports: Iterable[TrackReport], now_s: float) -> None:
        """The receiver's reports of sim time ``now_s``."""
        for report in reports:
            if not self.forwarding.streamed:
                self._fresh.append(report)
            elif report.ident in self._aircraft or len(self._aircraft) < self.forwarding.list_max:
                # A full list takes no newcomer (ArduPilot swaps out its furthest aircraft; the relay knows no
                # distances): a flood of made-up addresses cannot grow it.
                self._aircraft[report.ident] = (report, now_s)

    def fresh(self) -> list[TrackReport]:
        """The reports heard since the last call (a family that forwards as it hears)."""
        fresh, self._fresh = self._fresh, []
        return fresh

    def next_report(self, now_s: float) -> TrackReport | None:
        """The aircraft the ADSB_VEHICLE stream sends at sim time ``now_s``, if any (a streaming family)."""
        keep = self.forwarding.keep_s
        for ident in [i for i, (_, heard) in self._aircraft.items() if now_s - heard > keep]:
            del self._aircraft[ident]
        if self._send_index >= len(self._aircraft):
            if not self._aircraft or now_s - self._pass_start_s < self.forwarding.pass_interval_s - DUE_TOLERANCE_S:
                return None
            self._pass_start_s = now_s
            self._send_index = 0
        report = list(self._aircraft.values())[self._send_index][0]
        self._send_index += 1
        return report


# The system id a scripted live target sends from when its scenario names none (any sender will do
# for the ground station then: it follows the first FOLLOW_TARGET sender it hears).
DEFAULT_TARGET_SYSTEM_ID = 200


def scenario_senders(scenario, *, traffic: bool = True, target: bool = True,
                     target_system_id: int | None = None) -> tuple[ScriptedSender, ...]:
    """The senders of a scenario's live world (a :class:`gcs.scenarios.scenario.Scenario`, read by its
    attributes): each ``[[traffic]]`` (``traffic``), and the live target (``target``, if ``[target]``
    is live) playing the scenario's target script from ``target_system_id``, else the one it names,
    else :data:`DEFAULT_TARGET_SYSTEM_ID`. Raises :class:`TrafficError`."""
    senders = []
    if traffic:
        senders += [ScriptedSender(source=t.source, ident=t.ident, script=t.script, rate_hz=t.rate_hz,
                                   silences_s=t.silences_s, callsign=t.callsign) for t in scenario.traffic]
    live = scenario.live_target
    if target and live is not None:
        sysid = target_system_id or live.system_id or DEFAULT_TARGET_SYSTEM_ID
        senders.append(ScriptedSender(source=live.source, ident=sysid, script=scenario.target, rate_hz=live.rate_hz,
                                      silences_s=live.silences_s))
    return tuple(senders)
