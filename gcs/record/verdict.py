"""A flight's outcome as data: the properties a formation flight must keep, each judged from its
metrics, and whether all held (``metrics["verdict"]``).

``gcs run`` and ``gcs simulate`` exit with status 3 when the verdict failed (``gcs.cli.output``),
so that a script, a benchmark or CI can rely on the exit status instead of reading logs. The
checks, each judged only where the metrics say what it needs (an offline run has no link, so
no vehicle can be lost, released or late there):

* ``safety_distance``: no two active vehicles came closer than the scenario's safety distance.
* ``obstacle_clearance``: no active vehicle came closer to an obstacle than the clearance.
* ``flew_to_end``: the formation ran its planned time, every vehicle active at the end.
* ``none_lost``: no vehicle went silent long enough to be dropped from the formation (a
  vehicle lost and back counts: the formation flew without it for a while).
* ``none_released``: no vehicle was released to its pilot (disarmed, left the external mode).
* ``lag``: the ground station kept up with the vehicles: fewer than :data:`gcs.defaults.LATE_FRACTION` of
  the formation's ticks answered a period or more late (:mod:`gcs.flight.lag`), and no
  setpoint gap passed the autopilot's setpoint timeout. Over the whole flight, not per
  window: the flight's log says when a few seconds fell behind (a busy machine does that), the
  verdict fails a flight whose formation as a whole reacted late.
"""
from __future__ import annotations

from typing import Any

from gcs.defaults import LATE_FRACTION

# Every check, in the order a verdict lists them (a flight judges those its metrics support).
CHECKS = ("safety_distance", "obstacle_clearance", "flew_to_end", "none_lost", "none_released", "lag")
END_TOLERANCE_S = 1e-6  # sim_time_s is a whole number of periods; this absorbs its rounding


def _check(passed: bool, value: Any, limit: Any) -> dict[str, Any]:
    return {"passed": bool(passed), "value": value, "limit": limit}


def judge(metrics: dict[str, Any]) -> dict[str, Any]:
    """The verdict on a flight from its metrics (:mod:`gcs.record.metrics`, with the scenario's
    fields, ``planned_time_s`` and, for a MAVLink flight, ``released`` and ``lag``):
    ``{"passed": bool, "failed": [names], "checks": {name: {"passed", "value", "limit"}}}``."""
    checks: dict[str, dict[str, Any]] = {}
    closest, safety = metrics.get("min_pair_distance_m"), metrics.get("safety_distance_m")
    if safety is not None:
        checks["safety_distance"] = _check(closest is None or closest >= safety, closest, safety)
    clearance, limit = metrics.get("min_obstacle_distance_m"), metrics.get("min_obstacle_clearance_m")
    if limit is not None:
        checks["obstacle_clearance"] = _check(clearance is None or clearance >= limit, clearance, limit)
    planned = metrics.get("planned_time_s")
    if planned is not None:
        trajectory = metrics.get("trajectory") or [{}]
        inactive = [i for i, on in enumerate(trajectory[-1].get("active", [])) if not on]
        flown = metrics["sim_time_s"]
        checks["flew_to_end"] = _check(flown >= planned - END_TOLERANCE_S and not inactive,
                                       {"sim_time_s": flown, "inactive_at_end": inactive}, planned)
    if metrics.get("model") == "mavlink":
        lost = sorted({e["vehicle"] for e in metrics.get("events", []) if e.get("event") == "lost"})
        checks["none_lost"] = _check(not lost, lost, [])
    if "released" in metrics:
        released = metrics["released"]
        checks["none_released"] = _check(not released, sorted(released), [])
    lag = metrics.get("lag")
    if lag is not None:
        late_ok = lag["late_ticks"] < LATE_FRACTION * max(lag["ticks"], 1)
        checks["lag"] = _check(late_ok and lag["setpoint_gaps_beyond_timeout"] == 0, lag,
                               {"late_fraction": LATE_FRACTION, "setpoint_gaps_beyond_timeout": 0})
    failed = [name for name, check in checks.items() if not check["passed"]]
    return {"passed": not failed, "failed": failed, "checks": checks}


def describe_failures(verdict: dict[str, Any]) -> str:
    """One line naming each failed check with its value and limit ("" if it passed)."""
    parts = []
    for name in verdict["failed"]:
        check = verdict["checks"][name]
        parts.append(f"{name} ({_describe(name, check['value'], check['limit'])})")
    return "; ".join(parts)


def _describe(name: str, value: Any, limit: Any) -> str:
    if name == "safety_distance":
        return f"closest pair {value:.2f} m < {limit:g} m"
    if name == "obstacle_clearance":
        return f"closest obstacle {value:.2f} m < {limit:g} m"
    if name == "flew_to_end":
        inactive = value["inactive_at_end"]
        return (f"{value['sim_time_s']:.1f} of {limit:g} s"
                + (f", vehicles {', '.join(map(str, inactive))} inactive at the end" if inactive else ""))
    if name == "none_lost":
        return f"vehicles {', '.join(map(str, value))} lost"
    if name == "none_released":
        return f"{', '.join(value)} released"
    return (f"{value['late_ticks']} of {value['ticks']} ticks late (≥ {limit['late_fraction']:.0%}), "
            f"{value['setpoint_gaps_beyond_timeout']} setpoint gap(s) beyond the timeout")
