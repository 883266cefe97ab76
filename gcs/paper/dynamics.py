"""What the paper's constants imply for the leader alone, worked out in closed form for the report."""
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
