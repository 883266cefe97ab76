"""The live world of an offline run (``gcs simulate``): the scenario's scripted senders played as
``sitl-fleet`` plays them (:class:`sitl_sim.traffic.WorldSchedule`: each on its grid of formation
time, silent in its silences), their reports encoded as on the wire (:class:`protocol.track_report.TrackReport`,
WGS-84) and fed to the ground station's own :class:`gcs.environment.world.LiveWorld`, each arriving
at the tick it is sent: one scenario file, both paths, one filter.
"""
from __future__ import annotations

import numpy as np

from gcs.environment.reports import fleet_origin, observation
from gcs.environment.world import LiveWorld
from gcs.formation.controller import Surroundings
from gcs.scenarios.scenario import Scenario
from sitl_sim.traffic import WorldSchedule, scenario_senders


class OfflineFeed:
    """The scripted senders of ``scenario`` feeding a :class:`LiveWorld` on formation time."""

    def __init__(self, scenario: Scenario) -> None:
        self.world = LiveWorld(scenario)
        self.origin = fleet_origin(scenario)
        self.schedule = WorldSchedule(scenario_senders(scenario), self.origin)

    def surroundings(self, t_s: float, leader_pos_m: np.ndarray) -> Surroundings:
        """The reports due at tick time ``t_s`` observed, then the tick's target and obstacles."""
        for due in self.schedule.due(t_s):
            self.world.observe(observation(due.report, self.origin), t_s)
        return self.world.surroundings(t_s, leader_pos_m)


def is_live(scenario: Scenario) -> bool:
    """Whether ``scenario`` has anything that reports itself (a live target, traffic)."""
    return scenario.live_target is not None or bool(scenario.traffic)
