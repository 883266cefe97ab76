"""Hand-made runs of the reproduction, to judge and render without flying anything."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from gcs.flight.events import SetpointGapWarning
from gcs.paper.claims import CASES, group_of
from gcs.paper.flight_analysis import FlightSummary, ObstaclePass
from gcs.paper.runs import CaseRun, MavlinkRun, ReproduceConfig, Reproduction
from gcs.paper.verdicts import check_run, judge_claims
from gcs.scenarios.scenario import load_scenario

# A leader alone that reaches its target at z_d: every check holds.
CASE2 = FlightSummary(
    sim_time_s=600.0, min_pair_m=None, min_obstacle_m=None, leader_target_final_m=0.4, max_altitude_error_m=0.01,
    max_tilt_deg=2.0, max_overshoot_m=0.0, altitude_reached_s=0.0, reached_s=300.0, gathered_s=None,
    gathered_from_s=None, accompanied_s=None, member_links_at_start=0, first_steady_s=None, settled_s=None,
    obstacle_passes=(), final_pairs_m=(), leader_member_final_m=(), fig1_deviation_m=None, pairs_at_r0=0,
    final_pos_m=np.zeros((1, 3)))
# Seven robots that never gather: safe and clear of the obstacle, passed on time, nothing else holds.
SEVEN = replace(
    CASE2, sim_time_s=900.0, min_pair_m=15.0, min_obstacle_m=40.0, leader_target_final_m=0.5,
    max_altitude_error_m=0.1, max_overshoot_m=0.05, reached_s=700.0, member_links_at_start=2,
    obstacle_passes=(ObstaclePass(t_s=480.0, vehicle=3, distance_m=40.0),),
    final_pairs_m=tuple(float(d) for d in range(20, 41)), leader_member_final_m=(20.0, 20.5, 35.0, 40.0, 41.0, 60.0),
    fig1_deviation_m=12.0, pairs_at_r0=4, final_pos_m=np.zeros((7, 3)))
# The verdicts on the paper's statements of these two runs: case 2 reaches its target; seven robots
# avoid collisions and pass the obstacle about when the paper says; the other seven statements fail.
HELD, STATEMENTS = 3, 9


def gap_warnings(*gaps_s: float, timeout_s: float = 1.0) -> tuple[SetpointGapWarning, ...]:
    """One SetpointGapWarning per gap, all from vehicle 2."""
    return tuple(SetpointGapWarning(system_id=2, vehicle="px4-2", gap_s=gap, timeout_s=timeout_s,
                                    beyond_timeout=gap > timeout_s) for gap in gaps_s)


def case_run(scenario: str, summary: FlightSummary) -> CaseRun:
    """The offline run of ``scenario`` (a case of CASES) that ``summary`` describes, judged."""
    case = next(c for c in CASES if c.scenario == scenario)
    loaded = load_scenario(scenario)
    return CaseRun(case=case, scenario=loaded, metrics={}, summary=summary, wall_time_s=1.0,
                   verdict=check_run(group_of(case.group), loaded, summary))


def reproduction(*, seven_mavlink: MavlinkRun | None = None) -> Reproduction:
    """Case 2 and the printed seven-robot swarm offline, the swarm also over MAVLink if given."""
    runs = [case_run("paper-case2", CASE2), case_run("paper-seven", SEVEN)]
    runs[1].mavlink = seven_mavlink
    config = ReproduceConfig(sweeps=False, figures=False, command="pytest")
    return Reproduction(config=config, runs=runs, claims=judge_claims(runs), sweeps=None, total_wall_s=60.0)


def lagging_mavlink_run() -> MavlinkRun:
    """A seven-robot MAVLink flight whose ground station warned twice, retried after a faster attempt that lagged."""
    run = case_run("paper-seven", SEVEN)
    first = MavlinkRun(metrics={}, error=None, speedup=5.71, duration_s=900.0, wall_time_s=100.0,
                       setpoint_gap_warnings=gap_warnings(0.6, 1.7, 2.4))
    return MavlinkRun(metrics={}, error=None, speedup=2.86, duration_s=900.0, wall_time_s=300.0,
                      setpoint_gap_warnings=gap_warnings(0.55, 1.3), summary=SEVEN, verdict=run.verdict,
                      end_difference_m=0.25, discarded=first)
