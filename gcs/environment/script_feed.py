"""The scenario's scripted senders, sampled as the MAVLink senders play them (``sitl-fleet``,
``python -m sitl_sim.live_target``), for ``gcs simulate``: one scenario file, both paths.

Each sender reports its script's position and velocity at k/rate_hz (k = 0, 1, ...) of
formation time, except inside its silences [start, end); the reports go through the same
track table and filter as those heard over MAVLink (:mod:`gcs.environment.world`), stamped
with their sample time and arriving without delay.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from gcs.environment.tracks import Observation
from gcs.environment.world import LiveWorld
from gcs.formation.controller import Surroundings
from gcs.formation.targets import TargetModel
from gcs.scenarios.scenario import Scenario
from protocol.track_report import SOURCE_ADSB

DEFAULT_TARGET_SYSTEM_ID = 200  # the scripted FOLLOW_TARGET sender's, when the scenario names none


@dataclass(frozen=True, kw_only=True, eq=False)
class ScriptedSender:
    """One scripted body: who it reports as, its motion (fleet frame), how often, and when it is silent."""

    source: str
    ident: int
    script: TargetModel
    rate_hz: float
    silences_s: tuple[tuple[float, float], ...] = ()
    callsign: str = ""

    def silent(self, t_s: float) -> bool:
        """Whether the sender says nothing at ``t_s``."""
        return any(start <= t_s < end for start, end in self.silences_s)

    def reports(self, after_s: float, until_s: float) -> Iterator[tuple[float, Observation]]:
        """(sample time, observation) of every report in (after_s, until_s], in time order."""
        k = max(0, math.floor(after_s * self.rate_hz + 1e-9) + 1) if after_s >= 0 else 0
        while (t := k / self.rate_hz) <= until_s + 1e-9:
            k += 1
            if self.silent(t):
                continue
            yield t, Observation(source=self.source, ident=self.ident, pos_m=self.script.position_m(t),
                                 vel_mps=self.script.velocity_mps(t),
                                 stamp_s=None if self.source == SOURCE_ADSB else t, callsign=self.callsign)


def scripted_senders(scenario: Scenario, *, target_system_id: int) -> tuple[ScriptedSender, ...]:
    """The scenario's live target (if any, as ``target_system_id`` when it names none) and its traffic."""
    senders = []
    live = scenario.live_target
    if live is not None:
        senders.append(ScriptedSender(source=live.source, ident=live.system_id if live.system_id is not None
                                      else target_system_id, script=scenario.target, rate_hz=live.rate_hz,
                                      silences_s=live.silences_s))
    for traffic in scenario.traffic:
        senders.append(ScriptedSender(source=traffic.source, ident=traffic.ident, script=traffic.script,
                                      rate_hz=traffic.rate_hz, silences_s=traffic.silences_s,
                                      callsign=traffic.callsign))
    return tuple(senders)


class OfflineFeed:
    """The live world of an offline run: the scenario's scripted senders fed to a :class:`LiveWorld`
    on formation time, each report arriving at its sample time.

    Args:
        scenario: a scenario with a live target or traffic (:func:`is_live`).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.world = LiveWorld(scenario)
        self.senders = scripted_senders(scenario, target_system_id=DEFAULT_TARGET_SYSTEM_ID)
        self._fed_s = -math.inf

    def surroundings(self, t_s: float, leader_pos_m: np.ndarray) -> Surroundings:
        """Every report due up to ``t_s`` observed, in time order, then the tick's target and obstacles."""
        due = sorted((item for sender in self.senders for item in sender.reports(self._fed_s, t_s)),
                     key=lambda item: item[0])
        for t, obs in due:
            self.world.observe(obs, t)
        self._fed_s = t_s
        return self.world.surroundings(t_s, leader_pos_m)


def is_live(scenario: Scenario) -> bool:
    """Whether ``scenario`` has anything that reports itself (a live target, traffic)."""
    return scenario.live_target is not None or bool(scenario.traffic)
