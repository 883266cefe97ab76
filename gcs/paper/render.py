"""The report, ``docs/paper-reproduction.md``, as Markdown written from a
:class:`~gcs.paper.runs.Reproduction`: its runs, their verdicts and the sweeps.

Numbers are formatted here; nothing here types in a result or judges one (:mod:`gcs.paper.verdicts`
does).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from gcs.formation.potential import DEFAULT_FIELD
from gcs.offline.simulate import SETPOINT_LAG_WINDOW_S, position_loop_gains, start_positions_m
from gcs.paper.claims import ALTITUDE_TOLERANCE_M, CASES, CLAIM_SLACK, GROUPS, Group, group_of
from gcs.paper.dynamics import leader_dynamics, reach_time_estimate_s, regulator_lag
from gcs.paper.flight_analysis import DEFAULT_REACH_M, Track, farthest_member
from gcs.defaults import DEFAULT_RATE_HZ, MAVLINK_SPEEDUP_BUDGET, MAX_MAVLINK_SPEEDUP
from gcs.paper.runs import (CaseRun, MavlinkRun,
                            Reproduction)
from gcs.paper.sweeps import FLEET_SIZE_GRID, K4_GRID, TARGET_SPEED_GRID_MPS, SweepPoint
from gcs.study.variants import DEFAULT_GRID_JITTER_M, DEFAULT_GRID_SPACING_M, DEFAULT_SEED
from gcs.paper.text import fmt_at, fmt_m, fmt_s, fmt_t
from gcs.paper.verdicts import Outcome, RunVerdict
from gcs.record.definitions import DEFAULT_ALTITUDE_CAPTURE_M, DEFAULT_SETTLE_BAND_M, words
from gcs.scenarios.scenario import DEFAULT_MIN_OBSTACLE_CLEARANCE_M, DEFAULT_SAFETY_DISTANCE_M, load_scenario

_OUTCOME_WORDS = {Outcome.HOLDS: "holds", Outcome.FAILS: "**fails**", Outcome.TIMING_DIFFERS: "**timing differs**"}


def _checks_cell(verdict: RunVerdict) -> str:
    failed = verdict.failed
    return "PASS" if not failed else f"**FAIL**: {', '.join(c.name for c in failed)}"


def _paper_cell(group: Group) -> str:
    parts = []
    if group.gather_s is not None:
        parts.append(f"gather ~{group.gather_s:g}")
    if group.steady_s is not None:
        parts.append(f"stable ~{group.steady_s:g}")
    if group.settle_s is not None:
        parts.append(f"settle ~{group.settle_s:g}")
    return ", ".join(parts) if parts else "–"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines



def _figure_cells(run: CaseRun, names: Sequence[str], doc_dir: Path) -> list[str]:
    cells = []
    for name in names:
        path = run.figures.get(name)
        cells.append(f"![{run.case.scenario} {name}]({path.relative_to(doc_dir).as_posix()})" if path else "–")
    return cells


def _figure_block(runs: Sequence[CaseRun], group: Group, doc_dir: Path) -> list[str]:
    """The group's figures, one column per run (GitHub renders images in table cells)."""
    if not any(r.figures for r in runs):
        return ["(figures not drawn in this generation)"]
    header = [f"`{r.case.scenario}` ({'PASS' if r.passed else 'FAIL'})" for r in runs]
    rows = [[cell for r in runs for cell in _figure_cells(r, [name], doc_dir)] for name in group.plots]
    return _table(header, rows)


def render(rep: Reproduction) -> str:
    """The report (Markdown) of a :class:`Reproduction`."""
    cfg = rep.config
    doc_dir = cfg.out_dir
    out: list[str] = []
    add = out.extend

    def para(text: str) -> None:
        out.extend([text, ""])

    out += ["# Reproducing Dang & Horn, section VI", ""]
    para("This file is generated; do not edit it. It was written by "
         f"`{cfg.command}` (also `python -m gcs reproduce`), which flies every scenario below, checks it against "
         "the paper's words and writes this text and the figures under `figures/`. Every number here comes from "
         "the runs of that generation. The paper is `/work/shared/paper/dang-horn-formation-control.txt`, the "
         "readings of its OCR-damaged equations `ERRATA.md` beside it.")
    mav_note = ("not flown (`--no-mavlink`)" if not cfg.mavlink else
                f"every paper scenario again over MAVLink loopback: a `sitl-fleet` subprocess (PX4 personality, "
                f"{DEFAULT_RATE_HZ:g} Hz setpoints) and `gcs run`'s flight in-process, "
                + (f"at --speedup {cfg.speedup:g}" if cfg.speedup is not None else
                   f"at --speedup {MAVLINK_SPEEDUP_BUDGET:g}/N capped at {MAX_MAVLINK_SPEEDUP:g} "
                   f"for N vehicles")
                + (f", {cfg.mavlink_duration_s:g} s of formation at most (`--mavlink-duration`)"
                   if cfg.mavlink_duration_s is not None else ", for the full scenario duration"))
    cap = (f"at most {cfg.duration_cap_s:g} s each (`--duration-cap`)" if cfg.duration_cap_s
           else "the scenario's duration")
    add([f"* Offline: `gcs simulate` with model `{cfg.model}`, {cap}"
         + ("; again as point masses for comparison." if cfg.compare_point_mass and cfg.model != "point-mass" else "."),
         f"* MAVLink: {mav_note}.",
         f"* Sweeps: {'model `' + cfg.sweep_model + '`' if cfg.sweeps else 'not run (`--no-sweeps`)'}"
         + (f", {cfg.sweep_duration_s:g} s each." if cfg.sweep_duration_s and cfg.sweeps else "."),
         f"* Generation time: {rep.total_wall_s / 60:.1f} min wall (offline cases {rep.offline_wall_s:.0f} s, "
         f"MAVLink {rep.mavlink_wall_s:.0f} s, sweeps {rep.sweeps.wall_time_s if rep.sweeps else 0:.0f} s).", ""])

    _render_summary(rep, out, para)
    _render_definitions(out, para)
    _render_claims(rep, out, para)
    for group in GROUPS:
        runs = [r for r in rep.runs if r.case.group == group.key]
        _render_group(rep, group, runs, out, para, doc_dir)
    _render_leader(rep, out, para)
    _render_setpoint_forms(rep, out, para)
    _render_far_field(rep, out, para)
    _render_shape(rep, out, para)
    if rep.sweeps is not None:
        _render_sweeps(rep, out, para)
    _render_models(rep, out, para)
    _render_variants(rep, out, para)
    _render_limits(rep, out, para)
    return "\n".join(out).rstrip() + "\n"


def _render_summary(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Headline table", ""]
    para(f"Offline runs, model `{rep.config.model}`. Distances in m, times in s after the formation start. "
         "\"MAVLink Δ\" is the largest distance between a vehicle's position in the offline run and in the MAVLink "
         "flight at the end of the MAVLink flight. Properties: see [Definitions](#definitions); a failing one is "
         "named.")
    rows = []
    for run in rep.runs:
        s, group = run.summary, group_of(run.case.group)
        mav = run.mavlink
        delta = ("–" if mav is None else
                 f"error: {mav.error}" if mav.metrics is None else fmt_m(mav.end_difference_m, 3))
        rows.append([f"`{run.case.scenario}`", run.case.label, fmt_m(s.min_pair_m), fmt_m(s.min_obstacle_m),
                     fmt_m(s.leader_target_final_m, 3), fmt_m(s.max_altitude_error_m, 3), fmt_m(s.max_tilt_deg, 1),
                     fmt_t(s.gathered_s) if run.scenario.vehicle_count > 1 else "–",
                     fmt_t(s.settled_s) if run.scenario.vehicle_count > 1 else "–",
                     _paper_cell(group), delta, _checks_cell(run.verdict)])
    out += _table(["scenario", "reading", "min pair", "min obstacle", "leader–target at end", "altitude error",
                   "max tilt (°)", "gathered", "settled", "paper", "MAVLink Δ", "properties"], rows)
    out.append("")
    mav_runs = [r for r in rep.runs if r.mavlink is not None]
    if not mav_runs:
        return
    out += ["### Over MAVLink loopback", ""]
    rows = []
    for run in mav_runs:
        mav = run.mavlink
        assert mav is not None
        s = mav.summary
        if s is None:
            rows.append([f"`{run.case.scenario}`", f"{mav.duration_s:g}", f"{mav.speedup:.3g}",
                         f"{mav.wall_time_s:.0f}"] + ["–"] * 7 + [f"**FAIL**: {mav.error}", _discarded(mav) or "–"])
            continue
        assert mav.verdict is not None
        status = _checks_cell(mav.verdict)
        discarded = _discarded(mav)
        retried = f"retried; first attempt {discarded}" if discarded else None
        notes = "; ".join(x for x in (mav.trouble, retried) if x)
        rows.append([f"`{run.case.scenario}`", f"{s.sim_time_s:g}", f"{mav.speedup:.3g}", f"{mav.wall_time_s:.0f}",
                     fmt_m(s.min_pair_m), fmt_m(s.min_obstacle_m), fmt_m(s.leader_target_final_m, 3),
                     fmt_m(s.max_altitude_error_m, 3), fmt_m(s.max_tilt_deg, 1),
                     fmt_t(s.settled_s) if run.scenario.vehicle_count > 1 else "–",
                     fmt_m(mav.end_difference_m, 3), status, notes or "–"])
    out += _table(["scenario", "formation s", "speedup", "wall s", "min pair", "min obstacle", "leader–target at end",
                   "altitude error", "max tilt (°)", "settled", "Δ offline", "properties", "notes"], rows)
    out.append("")
    para("\"Δ offline\": as \"MAVLink Δ\" above. Notes name what makes a flight unfaithful: the ground station's "
         "warnings that a vehicle went more than half its setpoint timeout without a setpoint (it did not keep up "
         "with the sped-up fleet), vehicles released from the formation, samples with an inactive vehicle; such a "
         "flight is flown again at half the speed-up and the note keeps the first attempt's reason. \"wall s\" "
         "includes any discarded attempt. The MAVLink flights take off from the ground first and start the "
         "formation once every vehicle holds z_d; the offline runs of the planar cases start hovering at z_d, the "
         "same state. Case 1 is 3-D: offline its leader starts at rest on the ground and the field lifts it, over "
         "MAVLink it takes off to z_d first, so its Δ also measures that different start. The tilt over MAVLink "
         "includes the formation's first ticks right after the climb.")


def _report_words() -> dict[str, str]:
    """The words of :mod:`gcs.record.definitions` in the report's order, with the report's own beside them."""
    w = words(r_alpha_m=DEFAULT_FIELD.r_alpha_m)
    return {"gathered": w["gathered"] + " (stronger than \"every member within r^α of a neighbour or the leader\", "
                                        "which is also reported)",
            "joined (property)": "the fleet is gathered at the end of the run",
            "steady": w["steady"], "stable at (the paper's \"starts set stable\")": w["stable at"],
            "settled": w["settled"], "reached": w["reached"]}


def _render_definitions(out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Definitions", ""]
    out += [
        *(f"* **{word}**: {text}." for word, text in _report_words().items()),
        f"* Properties: **safety** closest pair ≥ the scenario's safety distance ({DEFAULT_SAFETY_DISTANCE_M:g} m in "
        f"every scenario here); **clearance** closest vehicle-obstacle distance ≥ the scenario's clearance "
        f"({DEFAULT_MIN_OBSTACLE_CLEARANCE_M:g} m); **reach** leader ≤ {DEFAULT_REACH_M:g} m from the target at the "
        f"end; **altitude** error ≤ {ALTITUDE_TOLERANCE_M:g} m once at z_d and never more than that above it; "
        f"**joined**; **gather** / **settle**: no later than {CLAIM_SLACK:g}× the paper's time.",
        f"* Altitude error and tilt are measured once every vehicle has reached z_d (within "
        f"{DEFAULT_ALTITUDE_CAPTURE_M:g} m); distances are 3-D.",
        "* Figures: `gcs.record.plots` (trajectory, top-down tracks with the fleet and its r^α links at five instants, "
        "pair distances, altitude, leader-target distance) and `gathering.png`, drawn by `gcs.paper.figures` "
        "because `gcs.record.plots` has no such figure: each member's distance to the leader, log scale, with the "
        "measured gather and settle times (solid) and the paper's (dotted).",
        ""]


def _render_claims(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## The paper's claims: which hold", ""]
    claims = rep.claims
    out += [f"{k + 1}. {v.statement}: {_OUTCOME_WORDS[v.outcome]}. {v.evidence}" for k, v in enumerate(claims.items)]
    out.append("")
    para(f"{claims.held} of {len(claims.items)} statements hold; the others fail or their timing differs, as marked.")


def _discarded(mav: MavlinkRun) -> str | None:
    """The attempt a MAVLink flight replaced, and why: "at 13.3x: 2 ground-station lag warnings ..."."""
    first = mav.discarded
    return None if first is None else f"at {first.speedup:.3g}x: {first.trouble}"


def _render_group(rep: Reproduction, group: Group, runs: Sequence[CaseRun], out: list[str],
                  para: Callable[[str], None], doc_dir: Path) -> None:
    out += [f"## {group.title} ({group.figures})", ""]
    para(f"> {group.quote}")
    rows = []
    for run in runs:
        s = run.summary
        passes = ", ".join(f"{p.t_s:.0f} s ({p.distance_m:.1f} m)" for p in s.obstacle_passes) or "–"
        swarm = run.scenario.vehicle_count > 1
        rows.append([f"`{run.case.scenario}`", run.case.label, fmt_s(s.reached_s), fmt_m(s.leader_target_final_m, 3),
                     fmt_s(s.gathered_s) if swarm else "–", fmt_s(s.accompanied_s) if swarm else "–",
                     fmt_s(s.first_steady_s) if swarm else "–", fmt_s(s.settled_s) if swarm else "–", passes,
                     _checks_cell(run.verdict)])
    out += _table(["scenario", "reading", "reached", "leader–target at end", "gathered", "each member accompanied",
                   "stable at", "settled", "closest obstacle approach", "properties"], rows)
    out.append("")
    for run in runs:
        failed = run.verdict.failed
        if failed:
            para(f"`{run.case.scenario}` fails: " + "; ".join(f"{c.name} ({c.detail})" for c in failed) + ".")
    out += _figure_block(runs, group, doc_dir)
    out.append("")


def _render_leader(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    c2 = rep.run("paper-case2")
    base = c2.scenario if c2 is not None else load_scenario("paper-case2")
    speed = float(np.linalg.norm(base.target.velocity_mps(0.0)))
    p = base.field
    dyn = leader_dynamics(p, speed)
    out += ["## The leader and the target", ""]
    para(f"Beyond r^τ = {p.r_tau_m:g} m the attraction (9) saturates at k_lt = {p.k_lt:g} N and the damping (6) "
         f"acts on the velocity relative to the target, so the relative motion obeys m r̈ = −k_lt n − k_vt ṙ "
         f"whatever the target's (constant) velocity: the leader closes at k_lt/k_vt = {dyn.closing_mps:.3f} m/s "
         f"relative to "
         f"the target (reached with time constant m/k_vt = {dyn.closing_time_constant_s:.2f} s), i.e. it flies at up "
         f"to |v_t| + {dyn.closing_mps:.3f} = {speed + dyn.closing_mps:.3f} m/s over ground for the paper's "
         f"|v_t| = {speed:.3f} m/s. Inside r^τ the spring is k_lt/r^τ = {p.k_lt / p.r_tau_m:.3g} N/m against "
         f"k_vt = {p.k_vt:g} N s/m: ζ = {dyn.damping_ratio:.1f}, poles {dyn.poles[0]:.4f} and {dyn.poles[1]:.3f} 1/s, "
         f"so the last metres take a slow time constant of {dyn.slow_time_constant_s:.0f} s "
         f"({dyn.slow_time_constant_s * math.log(p.r_tau_m / DEFAULT_REACH_M):.0f} s from r^τ down to "
         f"{DEFAULT_REACH_M:g} m). A constant-velocity target leaves no steady lag; the leader does keep up. Had "
         f"the damping acted on the leader's own velocity, it would top out at "
         f"{dyn.absolute_damping_max_speed_mps:.3f} m/s over ground and trail the paper's target by "
         f"k_vt |v_t| r^τ / k_lt = {dyn.absolute_damping_lag_m:.1f} m.")
    rows = []
    for run in rep.runs:
        if run.case.variant_of is not None:
            continue
        s = run.summary
        d0 = float(np.linalg.norm(start_positions_m(run.scenario)[run.scenario.leader]
                                  - run.scenario.target.position_m(0.0)))
        estimate = reach_time_estimate_s(p, dyn, d0, DEFAULT_REACH_M)
        rows.append([f"`{run.case.scenario}`", f"{d0:.0f}", f"{estimate:.0f}", fmt_s(s.reached_s),
                     fmt_m(s.leader_target_final_m, 3)])
    para("Time to reach the target, measured and estimated as (d0 − r^τ)/(k_lt/k_vt) + τ_slow "
         f"ln(min(d0, r^τ)/{DEFAULT_REACH_M:g} m) (d0: the leader's start distance from the target; the estimate "
         "ignores the obstacles and the start from rest):")
    out += _table(["scenario", "d0 (m)", "estimate (s)", "reached", "leader–target at end (m)"], rows)
    out.append("")
    if rep.sweeps is not None and rep.sweeps.speed:
        para("The target-speed sweep ([Sensitivity sweeps](#sensitivity-sweeps)) shows how much the reach time "
             "varies with the target speed.")


def _mavlink_lag_cell(mav: MavlinkRun | None) -> str:
    if mav is None:
        return "not flown"
    if mav.setpoint_lag is None:
        return f"– ({mav.trouble or 'no track'})"
    lag = mav.setpoint_lag
    return f"{lag.lag_m:.3f} at {lag.speed_mps:.3f} m/s ({mav.speedup:.3g}x{'; ' + mav.trouble if mav.trouble else ''})"


def _render_setpoint_forms(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    runs = [r for r in rep.runs if r.position_form is not None]
    if not runs:
        return
    out += ["## The paper's control form: position setpoints", ""]
    stiffness, damping = position_loop_gains()
    for run in runs:
        rate_hz = run.metrics["rate_hz"]
        speed = float(np.linalg.norm(run.scenario.target.velocity_mps(0.0)))
        pred = regulator_lag(stiffness, damping, speed, 1.0 / rate_hz)
        pos = run.position_form
        assert pos is not None
        para(f"The ground station sends every vehicle position, velocity and acceleration by default (`--setpoints "
             f"full`), so the vehicle's position loops (37)-(38) run with feed-forward. The paper's own form sends the "
             f"position alone (`gcs run --setpoints position`: a type_mask that ignores velocity and acceleration, "
             f"which sitl-fleet, like PX4 and ArduCopter, flies with zero desired velocity; `gcs simulate --setpoints "
             f"position`: the model's reference without them), and (37) is then a set-point regulator, "
             f"ẍ = (1+λ3λ4)(x_d − x) − (λ3+λ4)ẋ per unit U1/m. On a setpoint moving at a steady v (ẋ = v, ẍ = 0) it "
             f"sits e = (λ3+λ4) v / (1+λ3λ4) behind it: with the model's gains 1+λ3λ4 = {stiffness:g} 1/s² and "
             f"λ3+λ4 = {damping:g} 1/s and the paper's |v_t| = {speed:.3f} m/s, e = {pred.lag_m:.3f} m; with "
             f"feed-forward the error equation is homogeneous and e = 0.")
        para(f"Measured on `{run.case.scenario}` ({run.metrics['sim_time_s']:g} s): the mean, over the last "
             f"{SETPOINT_LAG_WINDOW_S:g} s, of how far the leader is behind the position its setpoint asked for, "
             f"along the setpoints' motion (`gcs.record.setpoint_lag`; negative: ahead), offline on the quadrotor "
             f"model and over MAVLink from the flight's `.tlog`. Each setpoint is the state for the end of a "
             f"{1000.0 / rate_hz:g} ms tick, held through the tick, so it leads the continuous reference by "
             f"v dt/2 = {pred.hold_lead_m:.3f} m on average: the prediction is e − v dt/2, and −v dt/2 with "
             f"feed-forward.")
        rows = []
        for label, metrics, summary, mav, feed_forward in (
                ("full (default)", run.metrics, run.summary, run.mavlink, True),
                ("position (paper)", pos.metrics, pos.summary, pos.mavlink, False)):
            rows.append([label, f"{pred.expected_m(feed_forward=feed_forward):.3f}",
                         fmt_m(metrics["leader_setpoint_lag_m"], 3), _mavlink_lag_cell(mav),
                         fmt_s(summary.reached_s), fmt_m(summary.leader_target_final_m, 3)])
        out += _table(["setpoints", "predicted lag (m)", "offline lag (m)", "MAVLink lag (m)", "reached (offline)",
                       "leader–target at end (offline, m)"], rows)
        out.append("")
        para("The leader still ends on the target in the paper's form: the law (13) acts on the *measured* "
             "position, so its reference point mass runs about e ahead of the target and the vehicle, e behind "
             "its reference, flies on the target itself. The lag shows between the vehicle and its setpoint, "
             "not between the leader and the target. The other MAVLink flights of this report use the default form.")


def _render_far_field(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Eq. (23): which reading reproduces the paper", ""]
    p = load_scenario("paper-seven").field
    cont = 2.0 * p.k3 * (p.r_alpha_m - p.r0_alpha_m)
    printed_v, cont_v = p.k4 / p.k_vl, cont / p.k_vl
    seven = load_scenario("paper-seven")
    lead = seven.initial_positions_m[seven.leader]
    d0 = np.linalg.norm(np.delete(seven.initial_positions_m, seven.leader, axis=0) - lead, axis=1)
    para(f"A member beyond r^α feels only the leader's far field and the damping k_vl (v_i − v_l) towards the "
         f"leader's velocity (22), so it copies the leader's velocity and closes in at |F|/k_vl relative to it: "
         f"{printed_v:.4f} m/s as printed (F = −k4 = −{p.k4:g} N) and {cont_v:.2f} m/s with the continuous reading "
         f"(F = −2k3(r^α − r0^α) = −{cont:g} N). The seven-robot members start "
         f"{d0.min():.0f}–{d0.max():.0f} m "
         f"from the leader; alone, the farthest would need {(d0.max() - p.r_alpha_m) / printed_v:.0f} s to reach "
         f"r^α as "
         f"printed and {(d0.max() - p.r_alpha_m) / cont_v:.0f} s with the continuous reading. The \"linear\" "
         f"reading (F = −k4 d) pulls with {p.k4 * p.r_alpha_m:g} N at r^α and more further out.")
    sw = rep.sweeps
    if sw is not None and sw.far_field:
        rows = []
        for key, points in sw.far_field.items():
            for point, reading in zip(points, ("printed", "continuous", "linear")):
                s = point.summary
                farthest = s.leader_member_final_m[-1] if s.leader_member_final_m else None
                rows.append([group_of(key).title, reading, fmt_s(s.gathered_s), fmt_s(s.settled_s), fmt_m(s.min_pair_m),
                             fmt_m(s.min_obstacle_m), fmt_m(farthest, 0)])
        para(f"All three readings on both swarms ({sw.far_field['three'][0].scenario.duration_s:g} s, model "
             f"`{rep.config.sweep_model}`):")
        out += _table(["swarm", "eq. (23) beyond r^α", "gathered", "settled", "min pair", "min obstacle",
                       "farthest member from the leader at the end (m)"], rows)
        out.append("")
    three = rep.run("paper-three")
    if three is not None and three.summary.leader_member_final_m:
        para(_lost_member_text(three, printed_v))
    seven_run, cont_run = rep.run("paper-seven"), rep.run("paper-seven-continuous")
    if seven_run is not None and cont_run is not None:
        g = group_of("seven")
        smallest = (sw.k4_verdicts["seven"].smallest_passing_k4_n if sw is not None and "seven" in sw.k4_verdicts
                    else None)
        below = [k for k in K4_GRID if smallest is not None and k < smallest]
        need = ("more than any k4 of the grid" if smallest is None else
                f"at least {smallest:g} N of the k4 grid" + (f" ({below[-1]:g} N is not enough)" if below else ""))
        para(f"So the damaged eq. (23) must give a pull beyond r^α of {need} for the paper's seven-robot "
             f"narrative: as printed the swarm gathers {fmt_at(seven_run.summary.gathered_s)} and settles "
             f"{fmt_at(seven_run.summary.settled_s)}; with the continuous reading it gathers "
             f"{fmt_at(cont_run.summary.gathered_s)} and settles {fmt_at(cont_run.summary.settled_s)} "
             f"(paper: ~{g.gather_s:g} s and ~{g.settle_s:g} s). See the k4 sweep for the values in between.")


def _lost_member_text(run: CaseRun, closing_mps: float) -> str:
    """What became of the member that ends farthest from the leader (three robots, as printed)."""
    r_beta = run.scenario.field.r_beta_m
    lost = farthest_member(Track.from_metrics(run.metrics), r_beta)
    text = (f"As printed, the three-robot swarm loses member {lost.vehicle}: it starts {lost.start_m:.0f} m from the "
            f"leader, is {lost.closest_m:.0f} m from it at the closest and {lost.end_m:.0f} m at the end.")
    dwell = lost.dwell
    if dwell is not None:
        text += (f" It first enters an obstacle's r^β (obstacle {dwell.first_obstacle + 1}) at "
                 f"{dwell.entered_s:.0f} s and spends {dwell.dwell_s:.0f} s in all inside the obstacles' r^β, "
                 f"moving at {dwell.mean_speed_mps:.2f} m/s on average against the leader's {dwell.leader_mean_speed_mps:.2f} "
                 f"m/s: the obstacle's repulsion and its damping −k_vo v_i (against a static obstacle, so on the "
                 f"absolute velocity) outweigh the {run.scenario.field.k4:g} N pull, and the gap it opens can only "
                 f"close at {closing_mps:.4f} m/s.")
    elif lost.obstacle_count:
        text += f" It never comes within r^β = {r_beta:g} m of an obstacle."
    text += (" The paper says the distances between the robots are constant from ~600 s on with the swarm on the "
             "target's trajectory, which the printed constant does not give.")
    return text


def _render_shape(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Formation shape", ""]
    para("Section IV's argument (ERRATA) shows only that an isolated pair is stable at d = r0^α; V jumps by "
         "k3(r^α − r0^α)² whenever a neighbour enters or leaves N^α, a pair beyond r^α feels nothing (so any "
         "separation beyond r^α is also an equilibrium), and the leader feels no member. Fig. 1 is therefore not "
         "what the law converges to. Measured final shapes (Fig. 1a read as the equilateral triangle of side r0^α, "
         "Fig. 1b as the hexagon, centre and six at r0^α):")
    rows = []
    for run in rep.runs:
        s = run.summary
        if run.scenario.vehicle_count < 2:
            continue
        rows.append([f"`{run.case.scenario}`", ", ".join(f"{d:.1f}" for d in s.leader_member_final_m),
                     f"{s.pairs_at_r0} of {len(s.final_pairs_m)}", fmt_m(s.fig1_deviation_m, 1)])
    out += _table(["scenario", "leader–member distances at the end (m)", "pairs at r0^α ± 1 m",
                   "max deviation from Fig. 1 (m)"], rows)
    out.append("")
    parts = []
    for run in rep.runs:
        s = run.summary
        if run.scenario.vehicle_count < 2:
            continue
        r0 = run.scenario.field.r0_alpha_m
        at_r0 = sum(1 for d in s.leader_member_final_m if abs(d - r0) <= DEFAULT_SETTLE_BAND_M)
        parts.append(f"`{run.case.scenario}` {at_r0} of {len(s.leader_member_final_m)}")
    para("Members at r0^α ± 1 m from the leader at the end: " + "; ".join(parts) + ". The leader-member spring (23) "
         "always acts, but the leader feels no member, members further than r^α apart do not interact at all, and "
         "crowded members push each other off r0^α: the final angles and spacings are whatever the approach left.")


def _sweep_rows(points: Sequence[SweepPoint], fmt: Callable[[float], str]) -> list[list[str]]:
    rows = []
    for point in points:
        s = point.summary
        rows.append([fmt(point.value), fmt_s(s.reached_s), fmt_m(s.leader_target_final_m, 3), fmt_s(s.gathered_s),
                     fmt_s(s.settled_s), fmt_m(s.min_pair_m), fmt_m(s.min_obstacle_m)])
    return rows


_SWEEP_HEADER = ["reached", "leader–target at end", "gathered", "settled", "min pair", "min obstacle"]


def _render_sweeps(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    sw = rep.sweeps
    assert sw is not None
    out += ["## Sensitivity sweeps", ""]
    para(f"Offline, model `{rep.config.sweep_model}` (justified in [Point mass or quadrotor](#point-mass-or-"
         f"quadrotor)), each scenario's full duration unless stated. Grids: k4 "
         f"{', '.join(f'{k:g}' for k in K4_GRID)} N; "
         f"target speed {', '.join(f'{v:g}' for v in TARGET_SPEED_GRID_MPS)} m/s; fleet size "
         f"{', '.join(str(n) for n in FLEET_SIZE_GRID)}.")
    for key, points in sw.k4.items():
        group = group_of(key)
        out += [f"### k_i^l4, {group.title.lower()} (eq. (23) as printed)", ""]
        out += _table(["k4 (N)"] + _SWEEP_HEADER + ["properties"],
                      [row + [_checks_cell(verdict)]
                       for row, verdict in zip(_sweep_rows(points, lambda v: f"{v:g}"), sw.k4_verdicts[key].verdicts)])
        out.append("")
        smallest = sw.k4_verdicts[key].smallest_passing_k4_n
        variant = next((c for c in CASES if c.group == key and c.variant_of is not None), None)
        variant_k4 = load_scenario(variant.scenario).field.k4 if variant is not None else None
        para(f"Smallest k4 of the grid for which every property holds: "
             f"{'none' if smallest is None else f'{smallest:g} N'}"
             + (f"; the variant `{variant.scenario}` uses {variant_k4:g} N"
                + (" (agrees)." if smallest is not None and variant_k4 == smallest
                   else " (**disagrees**: re-derive it).")
                if variant is not None else ".")
             + " k4 = 1.2 N as printed is the continuous reading exactly.")
    for key, points in sw.speed.items():
        group = group_of(key)
        out += [f"### Target speed, {group.title.lower()} (continuous reading)", ""]
        out += _table(["target speed (m/s)"] + _SWEEP_HEADER, _sweep_rows(points, lambda v: f"{v:g}"))
        out.append("")
    spans = []
    for key, points in sw.speed.items():
        reached = [p.summary.reached_s for p in points]
        never = sum(1 for r in reached if r is None)
        got = [r for r in reached if r is not None]
        title = group_of(key).title.lower()
        spans.append(f"{title}: reached between {min(got):.0f} and {max(got):.0f} s"
                     + (f", {never} speed(s) never" if never else "") if got else f"{title}: never")
    para("Once the relative velocity has settled, the leader's motion relative to the target does not depend on the "
         "target's velocity, and the members damp towards the leader's velocity; what the speed does change is the "
         "start (the leader starts at rest, i.e. at −v_t relative to the target) and the geometry of the obstacle "
         "encounters, whose damping acts on the absolute velocity. Across the speeds: " + "; ".join(spans) + ".")
    for reading, points in sw.fleet_size.items():
        out += [f"### Fleet size, eq. (23) {reading}", ""]
        example = points[0].scenario
        out += _table(["vehicles"] + _SWEEP_HEADER + ["member pairs within r^α at t = 0", "wall s"],
                      [row + [str(p.summary.member_links_at_start), f"{p.wall_time_s:.1f}"]
                       for row, p in zip(_sweep_rows(points, lambda v: f"{v:.0f}"), points)])
        out.append("")
    para(f"Layout (`gcs.study.variants.jittered_swarm`, seed {DEFAULT_SEED}): a square grid {DEFAULT_GRID_SPACING_M:g} m "
         f"apart, each vehicle moved by up to ±{DEFAULT_GRID_JITTER_M:g} m uniformly in x and y; the leader is the "
         f"vehicle nearest the centre; the paper's seven-robot target and obstacle offsets from the leader, pushed "
         f"out by the grid's half-diagonal; {example.duration_s:g} s.")


def _render_models(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    runs = [r for r in rep.runs if r.point_mass is not None]
    if not runs:
        return
    out += ["## Point mass or quadrotor", ""]
    para("The same scenarios as point masses, model (1) exactly, against the quadrotor runs above: the quadrotor "
         "tracks its reference (position, velocity and acceleration feed-forward) so closely that the sweeps may use "
         "point masses.")
    rows = []
    for run in runs:
        q, pm = run.summary, run.point_mass
        assert pm is not None
        rows.append([f"`{run.case.scenario}`", fmt_m(run.point_mass_difference_m, 3),
                     f"{fmt_m(q.min_pair_m)} / {fmt_m(pm.min_pair_m)}",
                     f"{fmt_m(q.min_obstacle_m)} / {fmt_m(pm.min_obstacle_m)}",
                     *((f"{fmt_t(q.gathered_s)} / {fmt_t(pm.gathered_s)}",
                        f"{fmt_t(q.settled_s)} / {fmt_t(pm.settled_s)}")
                       if run.scenario.vehicle_count > 1 else ("–", "–"))])
    out += _table(["scenario", "largest end-position difference (m)", "min pair q / pm", "min obstacle q / pm",
                   "gathered q / pm", "settled q / pm"], rows)
    out.append("")
    mav = [r for r in rep.runs if r.mavlink is not None and r.mavlink.end_difference_m is not None]
    if mav:
        worst = max(mav, key=lambda r: r.mavlink.end_difference_m or 0.0)
        para(f"Offline and MAVLink flights end at most {worst.mavlink.end_difference_m:.3f} m apart "
             f"(`{worst.case.scenario}`); see the MAVLink table.")


def _render_variants(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    variants = [r for r in rep.runs if r.case.variant_of is not None]
    if not variants:
        return
    out += ["## Variants added", ""]
    para("Where a claim fails with the paper's constants, the smallest change of the k4 grid that makes it hold, "
         "as its own scenario file in `gcs/scenarios/` (the paper scenarios are unchanged):")
    for run in variants:
        base = load_scenario(run.case.variant_of or "")
        base_run = rep.run(run.case.variant_of or "")
        fixed = run.verdict.newly_passed(base_run.verdict) if base_run is not None else ()
        out.append(f"* `{run.case.scenario}`: `{run.case.variant_of}` with k4 = {run.scenario.field.k4:g} N instead "
                   f"of {base.field.k4:g} N (eq. (23) as printed). Makes {', '.join(fixed) or 'nothing'} hold; "
                   f"properties: {_checks_cell(run.verdict)}; gathered {fmt_s(run.summary.gathered_s)}, settled "
                   f"{fmt_s(run.summary.settled_s)}.")
    out.append("")


def _render_limits(rep: Reproduction, out: list[str], para: Callable[[str], None]) -> None:
    out += ["## Limits of this reproduction", ""]
    items = [
        "The paper's figures are not in its OCR text: the comparison is with the times and events its text gives.",
        "Fig. 1 is not in the text; 1a is read as the equilateral triangle of side r0^α.",
        "The offline runs start hovering at z_d (the swarm cases); the MAVLink flights take off first, and their "
        "formation starts once every vehicle holds z_d.",
        "The λ gains of the backstepping loops are the errata's suggestions (the paper gives none).",
    ]
    if rep.config.mavlink_duration_s is not None:
        items.append(f"The MAVLink flights were cut to {rep.config.mavlink_duration_s:g} s (`--mavlink-duration`): "
                     "their settle and reach properties are checked on that shorter flight.")
    if rep.config.duration_cap_s is not None:
        items.append(f"Every offline case was cut to {rep.config.duration_cap_s:g} s (`--duration-cap`).")
    out += [f"* {item}" for item in items]
    out.append("")

