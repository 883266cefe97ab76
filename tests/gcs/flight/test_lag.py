"""The ground station's answer lag: said once when it falls behind the vehicles, once when it has caught up."""
from __future__ import annotations

import pytest

from gcs.flight.lag import CATCH_UP_WINDOWS, LATE_FRACTION, WINDOW_TICKS, AnswerLag

PERIOD_S = 0.05


def _window(lag: AnswerLag, start_tick: int, late_every: int | None, lag_s: float = PERIOD_S) -> list[str]:
    said = []
    for k in range(start_tick, start_tick + WINDOW_TICKS):
        due = k * PERIOD_S
        late = late_every is not None and k % late_every == 0
        message = lag.note(due, due + (lag_s if late else 0.0))
        if message is not None:
            said.append(message)
    return said


def _started() -> AnswerLag:
    """Past the first window, which is the start-up and not judged."""
    lag = AnswerLag(PERIOD_S)
    assert _window(lag, -WINDOW_TICKS, None) == []
    return lag


def test_on_time_answers_say_nothing():
    lag = _started()
    assert _window(lag, 0, None) == [] and _window(lag, WINDOW_TICKS, None) == []
    assert lag.late_ticks == 0 and not lag.behind


def test_a_late_start_is_counted_but_not_said():
    lag = AnswerLag(PERIOD_S)
    assert _window(lag, 0, 1) == []
    assert lag.late_ticks == WINDOW_TICKS and not lag.behind
    assert _window(lag, WINDOW_TICKS, None) == []


def test_a_few_late_ticks_are_counted_but_not_said():
    lag = _started()
    assert _window(lag, 0, 12) == []  # every 12th tick late
    assert lag.late_ticks == 9 < LATE_FRACTION * WINDOW_TICKS and not lag.behind


def test_falling_behind_is_said_once_and_catching_up_after_a_run_of_on_time_windows():
    lag = _started()
    [behind] = _window(lag, 0, 2, lag_s=2 * PERIOD_S)
    assert "behind the vehicles: 50 of the last 100 ticks" in behind and "up to 100 ms" in behind
    assert lag.behind and lag.worst_s == pytest.approx(2 * PERIOD_S)
    assert _window(lag, WINDOW_TICKS, 1) == []  # still behind: not said again
    start = 2 * WINDOW_TICKS
    for _ in range(CATCH_UP_WINDOWS - 1):  # on time, but not for long enough
        assert _window(lag, start, None) == []
        start += WINDOW_TICKS
    assert _window(lag, start, 5) == [] and lag.behind  # late again: the run starts over, unsaid
    start += WINDOW_TICKS
    said = [m for w in range(CATCH_UP_WINDOWS) for m in _window(lag, start + w * WINDOW_TICKS, None)]
    assert len(said) == 1 and "keeps up with the vehicles again" in said[0] and not lag.behind
    assert lag.late_ticks == 50 + WINDOW_TICKS + WINDOW_TICKS // 5


def test_a_report_less_than_a_period_ahead_is_on_time():
    lag = AnswerLag(PERIOD_S)
    _window(lag, 0, 1, lag_s=PERIOD_S / 2)  # the fleet ran one 40 Hz tick on: no report came in between
    assert lag.late_ticks == 0


def test_figures_judge_the_ticks_after_the_first_window():
    """The start's catch-up (the first window) is counted in all but not judged, as in the warnings."""
    lag = AnswerLag(0.05)
    for k in range(250):  # late on the first 50 ticks, then on every 20th
        lag.note(k * 0.05, k * 0.05 + (0.05 if k < 50 or k % 20 == 0 else 0.0))
    assert lag.figures() == {"ticks": 150, "late_ticks": 8, "late_ticks_in_all": 60, "behind_windows": 0,
                             "worst_s": 0.05}
