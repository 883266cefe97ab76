"""Moving obstacles (issue 18, item 7): what the paper's law does with an obstacle's velocity, and the
closest approach over a sweep of intruder speeds and crossing angles, offline.

The base is the packaged ``live-intruder-adsb``: the 3-robot swarm on its way to the paper's moving
target, and one ADS-B aircraft flying in the formation's plane through the point
:data:`CROSSING_POINT_M`, where the swarm passes about :data:`CROSSING_TIME_S` into the formation. Each
variant flies the aircraft through that point at that time at another speed and heading (angle from
east, counter-clockwise: 90° is the base's northbound crossing), through the ground station's own
track table and filter (:class:`gcs.offline.live_feed.OfflineFeed`), twice: with the paper's
obstacle damping k_vo (eq. 10, 20) and with it all but off (:data:`NO_DAMPING_K_VO`; FieldParams
refuses zero). Each run gives the aircraft's closest approach to the swarm, the closest pair, and how
far the leader ends from where it ends without the aircraft (how far the intruder carried the swarm).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gcs.defaults import Model
from gcs.formation.targets import ConstantVelocityTarget
from gcs.offline.simulate import simulate
from gcs.scenarios.scenario import Scenario, load_scenario

BASE_SCENARIO = "live-intruder-adsb"
CROSSING_POINT_M = (70.0, 57.0, 10.0)  # where the base scenario's aircraft meets the swarm's path
CROSSING_TIME_S = 51.0
SPEED_GRID_MPS: tuple[float, ...] = (2.0, 5.0, 8.0, 12.0)
ANGLE_GRID_DEG: tuple[float, ...] = (30.0, 60.0, 90.0, 120.0, 150.0)
NO_DAMPING_K_VO = 1e-6
DEFAULT_DURATION_S = 150.0


@dataclass(frozen=True, kw_only=True)
class IntruderRun:
    """One variant: the aircraft's speed and heading, the damping, and what the swarm did."""

    speed_mps: float
    angle_deg: float
    k_vo: float
    closest_approach_m: float
    closest_pair_m: float
    displaced_m: float


@dataclass(kw_only=True)
class MovingObstacles:
    """The sweep's runs, its settings and its wall time."""

    base: str
    duration_s: float
    k_vo: float
    clearance_m: float
    safety_m: float
    radius_m: float
    runs: list[IntruderRun] = field(default_factory=list)
    wall_time_s: float = 0.0

    def run(self, speed_mps: float, angle_deg: float, *, damped: bool) -> IntruderRun:
        k_vo = self.k_vo if damped else NO_DAMPING_K_VO
        return next(r for r in self.runs if (r.speed_mps, r.angle_deg, r.k_vo) == (speed_mps, angle_deg, k_vo))

    def smallest(self, *, damped: bool) -> IntruderRun:
        k_vo = self.k_vo if damped else NO_DAMPING_K_VO
        return min((r for r in self.runs if r.k_vo == k_vo), key=lambda r: r.closest_approach_m)


def intruder_variant(base: Scenario, *, speed_mps: float, angle_deg: float, k_vo: float) -> Scenario:
    """``base`` with its one aircraft through :data:`CROSSING_POINT_M` at :data:`CROSSING_TIME_S`, at
    ``speed_mps`` heading ``angle_deg`` (from east, counter-clockwise), and the field's k_vo set."""
    heading = math.radians(angle_deg)
    vel = speed_mps * np.array([math.cos(heading), math.sin(heading), 0.0])
    script = ConstantVelocityTarget(pos0_m=np.array(CROSSING_POINT_M) - vel * CROSSING_TIME_S, vel_mps=vel)
    traffic = replace(base.traffic[0], script=script)
    return replace(base, name=f"{base.name}-{speed_mps:g}mps-{angle_deg:g}deg", traffic=(traffic,),
                   field=replace(base.field, k_vo=k_vo))


def sweep(*, model: Model = "point-mass", duration_s: float = DEFAULT_DURATION_S,
          speeds_mps: Sequence[float] = SPEED_GRID_MPS, angles_deg: Sequence[float] = ANGLE_GRID_DEG,
          on_run: Callable[[Scenario], None] = lambda scenario: None) -> MovingObstacles:
    """Fly every (speed, angle) with and without the obstacle damping; see the module docstring."""
    wall0 = time.perf_counter()
    base = load_scenario(BASE_SCENARIO)
    alone = replace(base, name=f"{base.name}-no-traffic", traffic=())
    on_run(alone)
    leader_alone = np.array(simulate(alone, model=model, duration_s=duration_s).metrics["trajectory"][-1]["pos_m"][base.leader])
    result = MovingObstacles(base=base.name, duration_s=duration_s, k_vo=base.field.k_vo,
                             clearance_m=base.min_obstacle_clearance_m, safety_m=base.safety_distance_m,
                             radius_m=base.environment.radius_m(base.traffic[0]))
    for k_vo in (base.field.k_vo, NO_DAMPING_K_VO):
        for speed in speeds_mps:
            for angle in angles_deg:
                scenario = intruder_variant(base, speed_mps=speed, angle_deg=angle, k_vo=k_vo)
                on_run(scenario)
                m = simulate(scenario, model=model, duration_s=duration_s).metrics
                leader = np.array(m["trajectory"][-1]["pos_m"][base.leader])
                result.runs.append(IntruderRun(
                    speed_mps=speed, angle_deg=angle, k_vo=k_vo,
                    closest_approach_m=min(m["live"]["closest_approach_m"].values()),
                    closest_pair_m=m["min_pair_distance_m"], displaced_m=float(np.linalg.norm(leader - leader_alone))))
    result.wall_time_s = time.perf_counter() - wall0
    return result


def render(mo: MovingObstacles, para: Callable[[str], None], out: list[str]) -> None:
    """The report's section on moving obstacles, appended to ``out``."""
    speeds = sorted({r.speed_mps for r in mo.runs})
    angles = sorted({r.angle_deg for r in mo.runs})
    out += ["## Moving obstacles", ""]
    para(f"The paper's obstacle terms, eq. (10)-(12) and (19)-(21), repel a vehicle from every obstacle within r^β "
         f"and damp its velocity *relative to the obstacle's*, −k_vo (v_i − v_o). For a static obstacle that is a "
         f"brake; for a moving one it pulls the vehicle towards the obstacle's own velocity. Measured on "
         f"`{mo.base}` (the 3-robot swarm, an ADS-B aircraft crossing its path, influence radius {mo.radius_m:g} m), "
         f"offline, {mo.duration_s:g} s each, the aircraft through ({CROSSING_POINT_M[0]:g}, {CROSSING_POINT_M[1]:g}) m "
         f"at t = {CROSSING_TIME_S:g} s at each speed and heading (from east, counter-clockwise; 90° is the "
         f"scenario's own northbound crossing), tracked by the ground station's own filter "
         f"(`gcs.paper.moving_obstacles`, {mo.wall_time_s:.0f} s):")
    for damped in (True, False):
        k_vo = mo.k_vo if damped else NO_DAMPING_K_VO
        out += [f"Closest approach of the aircraft to the swarm / leader displaced from its flight without the aircraft, "
                f"m, k_vo = {k_vo:g}{' (Table I)' if damped else ' (damping off)'}:", ""]
        header = ["speed (m/s)"] + [f"{a:g}°" for a in angles]
        out += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for speed in speeds:
            cells = [f"{mo.run(speed, a, damped=damped).closest_approach_m:.1f} / "
                     f"{mo.run(speed, a, damped=damped).displaced_m:.0f}" for a in angles]
            out.append(f"| {speed:g} | " + " | ".join(cells) + " |")
        out.append("")
    with_d, without = mo.smallest(damped=True), mo.smallest(damped=False)
    pair_d = min(r.closest_pair_m for r in mo.runs if r.k_vo == mo.k_vo)
    pair_n = min(r.closest_pair_m for r in mo.runs if r.k_vo == NO_DAMPING_K_VO)
    damped = [r for r in mo.runs if r.k_vo == mo.k_vo]
    undamped = [mo.run(r.speed_mps, r.angle_deg, damped=False) for r in damped]
    gain = float(np.mean([d.closest_approach_m - u.closest_approach_m for d, u in zip(damped, undamped)]))
    moved_d = float(np.mean([r.displaced_m for r in damped]))
    moved_n = float(np.mean([r.displaced_m for r in undamped]))
    para(f"Smallest closest approach over the sweep: {with_d.closest_approach_m:.1f} m with the damping "
         f"({with_d.speed_mps:g} m/s at {with_d.angle_deg:g}°), {without.closest_approach_m:.1f} m without "
         f"({without.speed_mps:g} m/s at {without.angle_deg:g}°); the clearance is {mo.clearance_m:g} m. Closest pair: "
         f"{pair_d:.1f} m with the damping, {pair_n:.1f} m without (safety {mo.safety_m:g} m). What the damping term "
         f"does: it keeps the aircraft {gain:.1f} m further off at the closest (mean over the sweep), but while the "
         f"aircraft is within r^β it pulls the swarm's velocity towards the aircraft's and carries the swarm along: "
         f"the leader ends {moved_d:.0f} m from its flight without the aircraft on average, against {moved_n:.0f} m "
         f"pushed by the repulsion alone. A law meant for traffic would damp only the closing speed, not the whole relative "
         f"velocity; and a radius of influence wide enough for traffic pushes the swarm far off its path by itself.")
