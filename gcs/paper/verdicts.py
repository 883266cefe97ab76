"""Judging runs against the paper (:mod:`gcs.paper.claims`): checks of each run, verdicts on the
paper's statements, and why a MAVLink flight is not a faithful run, all as objects.

A :class:`Check` is one property of one run (measured value, bound, reason); a :class:`RunVerdict`
holds a run's checks; a :class:`ClaimVerdict` says whether one of the paper's statements holds,
with the numbers behind it. Counts and aggregates are taken from these, never from text.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from gcs.flight.events import SetpointGapWarning
from gcs.paper.claims import ALTITUDE_TOLERANCE_M, CLAIM_SLACK, SWARM_BASES, TIMING_TOLERANCE, Group, group_of
from gcs.paper.flight_analysis import DEFAULT_REACH_M, DEFAULT_STEADY_WINDOW_S, FlightSummary
from gcs.paper.sweeps import SweepPoint
from gcs.paper.text import fmt_at, fmt_m, fmt_s
from gcs.record.metrics import DEFAULT_SETTLE_BAND_M
from gcs.scenarios.scenario import Scenario

if TYPE_CHECKING:
    from gcs.paper.runs import CaseRun


@dataclass(frozen=True, kw_only=True)
class Check:
    """One property of a run.

    Attributes:
        name: the property (safety, clearance, reach, altitude, joined, gather, settle).
        passed: it holds.
        detail: the reason, with the numbers, for a reader.
        measured: the value judged (m or s; None: none was measured, or the property is not a number).
        bound: the limit it is judged against (same unit; None: not a number).
    """

    name: str
    passed: bool
    detail: str
    measured: float | None = None
    bound: float | None = None


@dataclass(frozen=True)
class RunVerdict:
    """The checks of one run, judged together."""

    checks: tuple[Check, ...]

    @property
    def passed(self) -> bool:
        """Every check holds."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that do not hold, in order."""
        return tuple(c for c in self.checks if not c.passed)

    def holds(self, name: str) -> bool:
        """The check ``name`` holds (or was not made for this run)."""
        return all(c.passed for c in self.checks if c.name == name)

    def newly_passed(self, base: RunVerdict) -> tuple[str, ...]:
        """The checks that hold here but not in ``base`` (what a variant fixes)."""
        return tuple(c.name for c in self.checks if c.passed and not base.holds(c.name))


def check_run(group: Group, scenario: Scenario, summary: FlightSummary) -> RunVerdict:
    """The paper's headline properties for one run of a case of ``group``.

    Every run: the leader ends within ``DEFAULT_REACH_M`` of the target, and no vehicle is
    more than ``ALTITUDE_TOLERANCE_M`` off z_d once there (nor ever above it by more).
    Swarms: no pair closer than the safety distance, the fleet gathered at the end, and
    the formation settled (and gathered) no later than ``CLAIM_SLACK`` × the paper's time.
    With obstacles: none closer than the clearance.
    """
    checks = []
    swarm = scenario.vehicle_count > 1
    if swarm:
        pair, safety = summary.min_pair_m, scenario.safety_distance_m
        checks.append(Check(name="safety", passed=pair is not None and pair >= safety, measured=pair, bound=safety,
                            detail=f"closest pair {fmt_m(pair)} m vs {safety:g} m"))
    if scenario.obstacles.count:
        gap, clearance = summary.min_obstacle_m, scenario.min_obstacle_clearance_m
        checks.append(Check(name="clearance", passed=gap is not None and gap >= clearance, measured=gap,
                            bound=clearance, detail=f"closest obstacle {fmt_m(gap)} m vs {clearance:g} m"))
    final = summary.leader_target_final_m
    checks.append(Check(name="reach", passed=final is not None and final <= DEFAULT_REACH_M, measured=final,
                        bound=DEFAULT_REACH_M,
                        detail=f"leader {fmt_m(final)} m from the target at the end (≤ {DEFAULT_REACH_M:g} m)"))
    alt = summary.max_altitude_error_m
    ok = alt is not None and alt <= ALTITUDE_TOLERANCE_M and summary.max_overshoot_m <= ALTITUDE_TOLERANCE_M
    checks.append(Check(name="altitude", passed=ok, measured=alt, bound=ALTITUDE_TOLERANCE_M,
                        detail=f"altitude error {fmt_m(alt)} m after reaching z_d, overshoot "
                               f"{fmt_m(max(summary.max_overshoot_m, 0.0))} m (≤ {ALTITUDE_TOLERANCE_M:g} m)"))
    if swarm:
        ok = summary.gathered_from_s is not None
        checks.append(Check(name="joined", passed=ok, measured=summary.gathered_from_s,
                            detail="every member linked to the leader within r^α at the end" if ok
                            else "a member is not linked to the leader at the end"))
    for name, measured, paper_s, what in (("gather", summary.gathered_s, group.gather_s, "gathered"),
                                          ("settle", summary.settled_s, group.settle_s, "settled")):
        if paper_s is not None:
            bound = CLAIM_SLACK * paper_s
            checks.append(Check(name=name, passed=measured is not None and measured <= bound, measured=measured,
                                bound=bound, detail=f"{what} at {fmt_s(measured)} (paper ~{paper_s:g} s)"))
    return RunVerdict(tuple(checks))


@dataclass(frozen=True, kw_only=True)
class K4Verdict:
    """A k4 sweep of one swarm judged: each point's verdict, and the smallest k4 for which every check holds.

    Attributes:
        verdicts: one per sweep point, in grid order.
        smallest_passing_k4_n: that k4, N (None: no k4 of the grid).
    """

    verdicts: tuple[RunVerdict, ...]
    smallest_passing_k4_n: float | None


def judge_k4_sweep(group: Group, points: Sequence[SweepPoint]) -> K4Verdict:
    """:func:`check_run` of each point of a k4 sweep of ``group``'s swarm."""
    verdicts = tuple(check_run(group, p.scenario, p.summary) for p in points)
    smallest = next((p.value for p, v in zip(points, verdicts) if v.passed), None)
    return K4Verdict(verdicts=verdicts, smallest_passing_k4_n=smallest)


class Outcome(enum.Enum):
    """What became of one of the paper's statements."""

    HOLDS = "holds"
    FAILS = "fails"
    TIMING_DIFFERS = "timing differs"


@dataclass(frozen=True, kw_only=True)
class ClaimVerdict:
    """One of the paper's statements, judged on one run.

    Attributes:
        statement: what is claimed, and of which run.
        outcome: whether it holds.
        evidence: the measured numbers behind the outcome, for a reader.
    """

    statement: str
    outcome: Outcome
    evidence: str

    @property
    def holds(self) -> bool:
        """The statement holds (its timing matching, where it gives one)."""
        return self.outcome is Outcome.HOLDS


@dataclass(frozen=True)
class ClaimVerdicts:
    """The verdicts on every statement of section VI the report judges, in the report's order."""

    items: tuple[ClaimVerdict, ...]

    @property
    def held(self) -> int:
        """How many statements hold."""
        return sum(1 for v in self.items if v.holds)


def _outcome(ok: bool) -> Outcome:
    return Outcome.HOLDS if ok else Outcome.FAILS


def compare_time(measured: float | None, paper: float) -> str:
    """'206 s, 2.9× earlier than the paper (~600 s)' and the like."""
    if measured is None:
        return f"never (paper ~{paper:g} s)"
    ratio = measured / paper if paper > 0 else math.inf
    if abs(ratio - 1.0) <= TIMING_TOLERANCE:
        how = "about as the paper"
    elif ratio < 1.0:
        how = f"{1 / ratio:.1f}× earlier than the paper" if measured > 0 else "from the start, earlier than the paper"
    else:
        how = f"{ratio:.1f}× later than the paper"
    return f"{measured:.0f} s, {how} (~{paper:g} s)"


def _single_leader_claims(c1: CaseRun | None, c2: CaseRun | None) -> list[ClaimVerdict]:
    items = []
    if c1 is not None:
        s = c1.summary
        items.append(ClaimVerdict(
            statement="Case 1, the leader reaches the static target", outcome=_outcome(c1.verdict.holds("reach")),
            evidence=f"It is within {DEFAULT_REACH_M:g} m at {fmt_s(s.reached_s)} and "
                     f"{fmt_m(s.leader_target_final_m, 3)} m away after {s.sim_time_s:g} s."))
        items.append(ClaimVerdict(
            statement="Case 1, \"the altitude of the leader is always kept stable\"",
            outcome=_outcome(c1.verdict.holds("altitude")),
            evidence="In this 3-D case the field itself lifts the leader from the ground (overdamped, like the "
                     f"horizontal approach): it is within {ALTITUDE_TOLERANCE_M:g} m of z_d at "
                     f"{fmt_s(s.altitude_reached_s)} and never above z_d by more than "
                     f"{fmt_m(max(s.max_overshoot_m, 0.0), 3)} m."
                     + (f" (Its \"altitude error\" of {fmt_m(s.max_altitude_error_m, 3)} m in the tables is the "
                        f"capture band itself: the climb approaches z_d from below.)" if s.max_overshoot_m <= 0.01
                        else "")))
    if c2 is not None:
        s = c2.summary
        items.append(ClaimVerdict(
            statement="Case 2, \"the trajectory of the leader is always to reach the trajectory of the target\"",
            outcome=_outcome(c2.verdict.holds("reach")),
            evidence=f"Within {DEFAULT_REACH_M:g} m at {fmt_s(s.reached_s)}, {fmt_m(s.leader_target_final_m, 3)} m "
                     "at the end; no steady lag (see [The leader and the target](#the-leader-and-the-target))."))
    return items


def _swarm_claims(group: Group, run: CaseRun) -> list[ClaimVerdict]:
    """The statements of section VI about ``group``'s swarm, on ``run``."""
    s, verdict = run.summary, run.verdict
    subject = f"{group.title}, `{run.case.scenario}` ({run.case.label})"
    r_beta = run.scenario.field.r_beta_m
    items = []
    vacuous = all(p.distance_m > r_beta for p in s.obstacle_passes)
    items.append(ClaimVerdict(
        statement=f"{subject}, no collision and obstacles avoided",
        outcome=_outcome(verdict.holds("safety") and verdict.holds("clearance")),
        evidence=f"Closest pair {fmt_m(s.min_pair_m)} m (safety {run.scenario.safety_distance_m:g} m), closest "
                 f"obstacle {fmt_m(s.min_obstacle_m)} m (clearance {run.scenario.min_obstacle_clearance_m:g} m)"
                 + ("; vacuously for the obstacles: no vehicle ever came within r^β of one." if vacuous else ".")))
    if group.obstacle_s:
        passes = "; ".join(f"obstacle {k + 1} closest at {p.t_s:.0f} s ({p.distance_m:.1f} m, vehicle {p.vehicle}"
                           + (")" if p.distance_m <= r_beta else f", never inside r^β = {r_beta:g} m: it never acts)")
                           for k, p in enumerate(s.obstacle_passes))
        matches = [abs(p.t_s - t) <= TIMING_TOLERANCE * t for p, t in zip(s.obstacle_passes, group.obstacle_s)]
        items.append(ClaimVerdict(
            statement=f"{subject}, obstacles passed at {' and '.join(f'~{t:g} s' for t in group.obstacle_s)}",
            outcome=Outcome.HOLDS if all(matches) else Outcome.TIMING_DIFFERS, evidence=f"Measured: {passes}."))
    if group.no_links_at_start:
        items.append(ClaimVerdict(
            statement=f"{subject}, \"at t=0 there are no communications between members\"",
            outcome=_outcome(s.member_links_at_start == 0),
            evidence=f"{s.member_links_at_start} member pairs start within r^α (ERRATA: p5–p6 at r0^α, p1–p3 at "
                     "exactly r^α)."))
    if group.gather_s is not None:
        items.append(ClaimVerdict(
            statement=f"{subject}, \"members have found their swarm\" by ~{group.gather_s:g} s",
            outcome=_outcome(verdict.holds("gather")),
            evidence=f"Gathered: {compare_time(s.gathered_s, group.gather_s)}; every member within r^α of another "
                     f"vehicle: {fmt_at(s.accompanied_s)}."))
    if group.steady_s is not None:
        ok = s.first_steady_s is not None and s.first_steady_s <= CLAIM_SLACK * group.steady_s
        items.append(ClaimVerdict(
            statement=f"{subject}, \"starts set stable at t={group.steady_s:g}s\"", outcome=_outcome(ok),
            evidence=f"First stable: {compare_time(s.first_steady_s, group.steady_s)}."))
    if group.broken_and_reset:
        broken = (s.first_steady_s is not None and s.settled_s is not None
                  and s.settled_s > s.first_steady_s + DEFAULT_STEADY_WINDOW_S)
        items.append(ClaimVerdict(
            statement=f"{subject}, \"broken while avoiding this obstacle and then reset\"", outcome=_outcome(broken),
            evidence=f"Stable at {s.first_steady_s:.0f} s, disturbed, settled for good at {s.settled_s:.0f} s."
            if broken else f"First stable at {fmt_s(s.first_steady_s)}, settled for good at {fmt_s(s.settled_s)}: "
                           "no break and reset is seen."))
    if group.settle_s is not None:
        items.append(ClaimVerdict(
            statement=f"{subject}, the formation is stable for good from ~{group.settle_s:g} s",
            outcome=_outcome(verdict.holds("settle")),
            evidence=f"Settled: {compare_time(s.settled_s, group.settle_s)}; the fleet is "
                     f"{'gathered' if s.gathered_from_s is not None else '**not gathered**'} at the end."))
    return items


def _shape_claim(run: CaseRun) -> ClaimVerdict | None:
    """Fig. 1's configuration, on a swarm run (None: no Fig. 1 shape for its size)."""
    deviation = run.summary.fig1_deviation_m
    if deviation is None:
        return None
    shape = "the equilateral triangle of side r0^α" if run.scenario.vehicle_count == 3 else "the hexagon"
    return ClaimVerdict(
        statement=f"`{run.case.scenario}` ends in Fig. 1's configuration ({shape})",
        outcome=_outcome(deviation <= 2 * DEFAULT_SETTLE_BAND_M),
        evidence=f"Its sorted pair distances differ from it by up to {deviation:.1f} m "
                 "(see [Formation shape](#formation-shape)).")


def judge_claims(runs: Sequence[CaseRun]) -> ClaimVerdicts:
    """The verdicts on section VI's statements, from the runs (a statement whose run is missing is
    left out); the swarm statements are judged on each paper scenario, not on the variants."""
    by_name = {r.case.scenario: r for r in runs}
    items = _single_leader_claims(by_name.get("paper-case1"), by_name.get("paper-case2"))
    swarm_runs = [(key, r) for key in SWARM_BASES for r in runs if r.case.group == key and r.case.variant_of is None]
    for key, run in swarm_runs:
        items += _swarm_claims(group_of(key), run)
    items += [v for v in (_shape_claim(run) for _, run in swarm_runs) if v is not None]
    return ClaimVerdicts(tuple(items))


TroubleKind = Literal["error", "lag", "released", "stale"]


@dataclass(frozen=True, kw_only=True)
class Trouble:
    """Why a MAVLink flight is not a faithful run of the formation.

    Attributes:
        kind: the flight failed (error), the ground station lagged (lag), a vehicle was released
            from the formation (released), or samples have an inactive vehicle (stale).
        reason: the same for a reader, with the numbers.
    """

    kind: TroubleKind
    reason: str


def flight_troubles(*, error: str | None, setpoint_gap_warnings: Sequence[SetpointGapWarning],
                    metrics: dict[str, Any] | None) -> tuple[Trouble, ...]:
    """What makes a MAVLink flight unfaithful, from its error, the flight's setpoint-gap warnings
    (:mod:`gcs.flight.events`) and its metrics (``released`` and each sample's ``active``)."""
    troubles = []
    if error:
        troubles.append(Trouble(kind="error", reason=error))
    if setpoint_gap_warnings:
        longest_s = max(w.gap_s for w in setpoint_gap_warnings)
        troubles.append(Trouble(kind="lag", reason=f"{len(setpoint_gap_warnings)} ground-station lag warnings "
                                                   f"(gaps up to {longest_s:.2f} s)"))
    if metrics is not None:
        released = metrics.get("released") or {}
        troubles += [Trouble(kind="released", reason=f"{name} released: {why}") for name, why in released.items()]
        stale = sum(1 for e in metrics.get("trajectory", []) if not all(e.get("active", [True])))
        if stale:
            troubles.append(Trouble(kind="stale", reason=f"{stale} trajectory samples with an inactive vehicle"))
    return tuple(troubles)
