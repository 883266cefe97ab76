"""What the paper's constants, and the vehicle's position loops (37)-(38), imply for the leader alone,
worked out in closed form for the report."""
from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.formation.potential import FieldParams


@dataclass(frozen=True, kw_only=True)
class LeaderDynamics:
    """What eq. (6)-(9) imply for the leader alone (Table I values), from the constants.

    Attributes:
        closing_mps: relative speed towards the target beyond r^τ, k_lt/k_vt, m/s.
        closing_time_constant_s: time constant of reaching it, m/k_vt, s.
        poles: the two real poles inside r^τ, m s² + k_vt s + k_lt/r^τ = 0, 1/s.
        damping_ratio: ζ = k_vt / (2 √(m k_lt / r^τ)).
        slow_time_constant_s: −1/(slow pole), s.
        absolute_damping_lag_m: the steady lag inside r^τ if the damping acted on the leader's own
            velocity instead, k_vt |v_t| r^τ / k_lt, for the paper's |v_t|, m.
        absolute_damping_max_speed_mps: the fastest target such a leader could follow, k_lt/k_vt, m/s.
    """

    closing_mps: float
    closing_time_constant_s: float
    poles: tuple[float, float]
    damping_ratio: float
    slow_time_constant_s: float
    absolute_damping_lag_m: float
    absolute_damping_max_speed_mps: float


def leader_dynamics(params: FieldParams, target_speed_mps: float) -> LeaderDynamics:
    """:class:`LeaderDynamics` of ``params`` for a target at ``target_speed_mps``."""
    m, kv, k, r = params.mass_kg, params.k_vt, params.k_lt, params.r_tau_m
    stiffness = k / r
    root = math.sqrt(max(kv * kv - 4.0 * m * stiffness, 0.0))
    poles = ((-kv + root) / (2.0 * m), (-kv - root) / (2.0 * m))
    return LeaderDynamics(closing_mps=k / kv, closing_time_constant_s=m / kv, poles=poles,
                          damping_ratio=kv / (2.0 * math.sqrt(m * stiffness)),
                          slow_time_constant_s=-1.0 / poles[0],
                          absolute_damping_lag_m=kv * target_speed_mps * r / k,
                          absolute_damping_max_speed_mps=k / kv)


def reach_time_estimate_s(params: FieldParams, dyn: LeaderDynamics, start_distance_m: float,
                          reach_m: float) -> float:
    """Time for the leader to come within ``reach_m`` of the target from ``start_distance_m`` away, s:
    (d0 − r^τ)/(k_lt/k_vt) at the saturated closing speed, then τ_slow ln(min(d0, r^τ)/reach_m) on the
    slow pole; ignores the obstacles and the start from rest."""
    return (max(start_distance_m - params.r_tau_m, 0.0) / dyn.closing_mps
            + dyn.slow_time_constant_s * math.log(min(start_distance_m, params.r_tau_m) / reach_m))


@dataclass(frozen=True, kw_only=True)
class RegulatorLag:
    """What the position loops (37)-(38) predict for a setpoint moving at a constant speed v.

    Per unit of U1/m, (37) is ẍ = (1+λ3λ4)(x_d − x) − (λ3+λ4)ẋ: a set-point regulator, with no term
    in ẋ_d. On a steady ramp (ẋ = v, ẍ = 0) it sits e = (λ3+λ4) v / (1+λ3λ4) behind x_d; fed the
    ramp's velocity and acceleration forward (the "full" form) the error equation is homogeneous
    and e = 0.

    The lag a run measures is against the setpoint for the end of each control tick of dt, which the
    vehicle is given at the start of the tick and holds through it: on average the held setpoint
    leads the ramp by v dt/2, so a vehicle that tracks it sits that much closer to (full form:
    ahead of) the setpoint at the tick's end.

    Attributes:
        stiffness_per_s2: 1 + λ3λ4.
        damping_per_s: λ3 + λ4.
        speed_mps: v.
        tick_s: dt.
        lag_m: e, the paper form's steady lag behind the continuous ramp, m.
        hold_lead_m: v dt / 2, m.
    """

    stiffness_per_s2: float
    damping_per_s: float
    speed_mps: float
    tick_s: float
    lag_m: float
    hold_lead_m: float

    def expected_m(self, *, feed_forward: bool) -> float:
        """The lag behind the end-of-tick setpoint a run should measure, m (negative: ahead)."""
        return (0.0 if feed_forward else self.lag_m) - self.hold_lead_m


def regulator_lag(stiffness_per_s2: float, damping_per_s: float, speed_mps: float, tick_s: float) -> RegulatorLag:
    """:class:`RegulatorLag` of a loop ẍ = k(x_d − x) − c ẋ (k = ``stiffness_per_s2``, c = ``damping_per_s``)
    following a setpoint at ``speed_mps``, given once per ``tick_s``."""
    return RegulatorLag(stiffness_per_s2=stiffness_per_s2, damping_per_s=damping_per_s, speed_mps=speed_mps,
                        tick_s=tick_s, lag_m=damping_per_s * speed_mps / stiffness_per_s2,
                        hold_lead_m=speed_mps * tick_s / 2.0)
