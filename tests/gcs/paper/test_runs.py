"""Flying the cases: MAVLink flights carry the flight's lag warnings as data, and one that lagged is flown again."""
from __future__ import annotations

import pytest

import gcs.flight.demo
from gcs.flight.run import FlightFailed, RunResult
from gcs.offline.simulate import simulate
from gcs.paper.claims import CASES
from gcs.paper.runs import ReproduceConfig, ReproduceInterrupted, fly_mavlink, mavlink_speedup, run_case
from gcs.scenarios.scenario import load_scenario
from tests.gcs.paper.synthetic import gap_warnings

CASE2 = next(c for c in CASES if c.scenario == "paper-case2")
SHORT_S = 20.0


def test_mavlink_speedup_shares_the_budget():
    assert mavlink_speedup(1) == 20.0
    assert mavlink_speedup(7) == pytest.approx(40.0 / 7)
    assert mavlink_speedup(1000) == 1.0


def _fake_flights(monkeypatch, *outcomes):
    """Replace fly_demo by flights that return (or raise) ``outcomes`` in turn; returns the speed-ups asked for."""
    speedups = []

    async def fly_demo(scenario, name, *, speedup, duration_s, **kwargs):
        speedups.append(speedup)
        outcome = outcomes[len(speedups) - 1]
        if isinstance(outcome, Exception):
            raise outcome
        return outcome(scenario, duration_s)

    monkeypatch.setattr(gcs.flight.demo, "fly_demo", fly_demo)
    return speedups


def _flown(*, lag_gaps_s=()):
    def flight(scenario, duration_s):
        metrics = simulate(scenario, duration_s=duration_s, model="point-mass").metrics
        return RunResult(metrics=metrics, wall_time_s=1.0, interrupted=False,
                         setpoint_gap_warnings=gap_warnings(*lag_gaps_s))
    return flight


def test_a_flight_with_setpoint_gap_warnings_lags(monkeypatch):
    _fake_flights(monkeypatch, _flown(lag_gaps_s=(0.6, 1.25)))
    mav = fly_mavlink(CASE2, load_scenario("paper-case2"), duration_s=SHORT_S, speedup=20.0)
    assert mav.lagging and mav.error is None
    assert [t.kind for t in mav.troubles] == ["lag"]
    assert mav.trouble == "2 ground-station lag warnings (gaps up to 1.25 s)"


def test_a_failed_flight_keeps_its_warnings(monkeypatch):
    _fake_flights(monkeypatch, FlightFailed("vehicle 1 lost", metrics=None, setpoint_gap_warnings=gap_warnings(0.7)))
    mav = fly_mavlink(CASE2, load_scenario("paper-case2"), duration_s=SHORT_S, speedup=20.0)
    assert mav.lagging and mav.metrics is None
    assert mav.trouble == "vehicle 1 lost; 1 ground-station lag warnings (gaps up to 0.70 s)"


def test_a_lagging_flight_is_flown_again_at_half_the_speedup(monkeypatch):
    speedups = _fake_flights(monkeypatch, _flown(lag_gaps_s=(0.6,)), _flown())
    config = ReproduceConfig(model="point-mass", duration_cap_s=SHORT_S, sweeps=False, figures=False)
    run = run_case(CASE2, config, progress=lambda message: None)
    mav = run.mavlink
    assert speedups == [20.0, 10.0]
    assert mav is not None and not mav.lagging and mav.trouble is None and mav.verdict is not None
    assert mav.discarded is not None and mav.discarded.lagging and mav.discarded.speedup == 20.0


def test_an_interrupted_flight_stops_the_reproduction_and_is_not_flown_again(monkeypatch):
    """SIGTERM during a MAVLink flight lands the vehicles; the reproduction then stops, it does not retry."""
    def interrupted(scenario, duration_s):
        return RunResult(metrics=None, wall_time_s=1.0, interrupted=True)

    speedups = _fake_flights(monkeypatch, interrupted, _flown())
    config = ReproduceConfig(model="point-mass", duration_cap_s=SHORT_S, sweeps=False, figures=False)
    with pytest.raises(ReproduceInterrupted, match="interrupted during its MAVLink flight"):
        run_case(CASE2, config, progress=lambda message: None)
    assert speedups == [20.0]
