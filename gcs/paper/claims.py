"""What section VI of Dang & Horn claims, as data: the paper's cases with its words and times,
the scenarios flown for each, and the tolerances within which a claim counts as reproduced.

Nothing here flies or judges; :mod:`gcs.paper.verdicts` judges runs against these.
"""
from __future__ import annotations

from dataclasses import dataclass

# A time the paper gives counts as reproduced when the run gets there no later than this factor of it.
CLAIM_SLACK = 1.5
# Two event times (e.g. an obstacle pass) "match" within this fraction of the paper's value.
TIMING_TOLERANCE = 0.5
ALTITUDE_TOLERANCE_M = 0.5


@dataclass(frozen=True, kw_only=True)
class Group:
    """One of the paper's simulation cases, with what the paper says about it.

    Attributes:
        key: short name.
        title: section title in the report.
        figures: the paper's figure numbers.
        quote: the paper's words about the result (section VI).
        gather_s: "members have found their swarm" by this time, s.
        steady_s: "the organization of the swarm starts set stable" at this time, s.
        settle_s: the formation is stable for good from this time, s.
        obstacle_s: the obstacles are avoided at these times, one per obstacle, s.
        no_links_at_start: "at initial time t=0 there are no communications between members".
        broken_and_reset: the formation "is broken while avoiding this obstacle and then it is reset".
        plots: figure files (of :mod:`gcs.record.plots`, or ``gathering.png``) shown for it.
        compare_setpoint_forms: also fly it with position-only setpoints (the paper's control form)
            beside the default form with feed-forward, to measure each one's tracking lag.
    """

    key: str
    title: str
    figures: str
    quote: str
    gather_s: float | None = None
    steady_s: float | None = None
    settle_s: float | None = None
    obstacle_s: tuple[float, ...] = ()
    no_links_at_start: bool = False
    broken_and_reset: bool = False
    plots: tuple[str, ...] = ()
    compare_setpoint_forms: bool = False


@dataclass(frozen=True, kw_only=True)
class Case:
    """A scenario flown for the report: a paper scenario or a variant of one.

    Attributes:
        scenario: packaged scenario name.
        group: :attr:`Group.key`.
        label: how tables name it (the eq. (23) reading or the change).
        variant_of: the paper scenario it changes (None: it is a paper scenario).
        mavlink: also fly it over MAVLink loopback.
    """

    scenario: str
    group: str
    label: str
    variant_of: str | None = None
    mavlink: bool = True


GROUPS: tuple[Group, ...] = (
    Group(key="case1", title="Case 1: static target", figures="Fig. 8",
          quote="while reaching to the position of the target the altitude of the leader is always kept stable "
                "by the controller (36)",
          plots=("trajectory_3d.png", "altitude.png")),
    Group(key="case2", title="Case 2: moving target", figures="Fig. 9",
          quote="The trajectory of the leader is always to reach the trajectory of the target",
          plots=("top_down.png", "leader_target.png"), compare_setpoint_forms=True),
    Group(key="three", title="Three robots, two obstacles", figures="Figs. 10 and 11",
          quote="At t=100s and t=150s the swarm avoided obstacles effectively, but the formation is broken while "
                "avoiding these obstacles (distances between robots in the swarm always changes from t=0 to "
                "t=600s [...]). Since time t=600s the stability of the swarm is set and maintained [...], swarm's "
                "trajectory always reached the target's trajectory.",
          settle_s=600.0, obstacle_s=(100.0, 150.0),
          plots=("top_down.png", "pair_distances.png", "gathering.png")),
    Group(key="seven", title="Seven robots, one obstacle", figures="Fig. 12",
          quote="at initial time t=0 there are no communications between members in swarm, but after time t=100s, "
                "under the effect of the attractive force field of the leader these members have found their swarm "
                "quickly. The organization of the swarm starts set stable at t=200s. Obstacle avoidance is achieved "
                "successfully at t=500s. However, the stability and robustness of swarm is broken while avoiding "
                "this obstacle and then it is reset at t=700s",
          gather_s=100.0, steady_s=200.0, settle_s=700.0, obstacle_s=(500.0,), no_links_at_start=True,
          broken_and_reset=True,
          plots=("top_down.png", "pair_distances.png", "gathering.png")),
)

# The variants' k4 is the smallest of sweeps.K4_GRID that makes every check hold (the report
# recomputes that smallest value from the sweep and says whether it still agrees).
CASES: tuple[Case, ...] = (
    Case(scenario="paper-case1", group="case1", label="Table I"),
    Case(scenario="paper-case2", group="case2", label="Table I"),
    Case(scenario="paper-three", group="three", label="as printed"),
    Case(scenario="paper-three-continuous", group="three", label="continuous"),
    Case(scenario="paper-three-k4-0.1", group="three", label="printed, k4 = 0.1 N", variant_of="paper-three",
         mavlink=False),
    Case(scenario="paper-seven", group="seven", label="as printed"),
    Case(scenario="paper-seven-continuous", group="seven", label="continuous"),
    Case(scenario="paper-seven-k4-0.5", group="seven", label="printed, k4 = 0.5 N", variant_of="paper-seven",
         mavlink=False),
)

# The swarms' paper scenarios, by group: (eq. (23) as printed, its continuous reading); the sweeps start from them.
SWARM_BASES = {"three": ("paper-three", "paper-three-continuous"), "seven": ("paper-seven", "paper-seven-continuous")}


def group_of(key: str) -> Group:
    """The :class:`Group` named ``key``."""
    return next(g for g in GROUPS if g.key == key)

