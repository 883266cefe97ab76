"""Running a study: the points not yet in its table, flown by a runner, each row written as it lands."""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from gcs.study.runner import Job, Runner
from gcs.study.spec import StudySpec, point_scenario
from gcs.study.table import TableWriter, read_done, row_of


@dataclass(frozen=True, kw_only=True)
class StudyOutcome:
    """What a run of a study did.

    Attributes:
        total: the study's points.
        already: points found in the table from an earlier run (not flown again).
        flown: points flown by this run.
        failed_verdicts: points of the whole table whose flight failed its verdict.
        wall_time_s: this run's wall time, s.
        flight_time_s: the sum of this run's flights' own wall times, s (what one after another would take,
            less each flight's start-up).
    """

    total: int
    already: int
    flown: int
    failed_verdicts: int
    wall_time_s: float
    flight_time_s: float


def run_study(spec: StudySpec, runner: Runner, *, on_flown: Callable[[int, int], None] | None = None) -> StudyOutcome:
    """Fly the points of ``spec`` that its table does not hold yet, appending a row for each.

    ``on_flown(done, total)`` is called after each row (done counts the table's rows).

    Raises:
        TableError: the table cannot be read or written, or belongs to another study.
        StudyError: a point's scenario cannot be built.
    """
    start = time.perf_counter()
    by_key = {point.key: point for point in spec.points}
    done_rows = read_done(spec.table, axes=spec.axes, keys=set(by_key))
    done = {row["point"] for row in done_rows}
    failed = sum(row.get("verdict_passed") == "False" for row in done_rows)
    jobs = [Job(key=point.key, scenario=point_scenario(spec.base, point), model=spec.model,
                duration_s=spec.duration_s) for point in spec.points if point.key not in done]
    writer = TableWriter(spec.table)
    flight_time = 0.0
    count = len(done)
    if on_flown is not None:
        on_flown(count, len(spec.points))
    for flown in runner.fly(jobs):
        writer.append(row_of(flown, by_key[flown.key].params))
        failed += not flown.metrics["verdict"]["passed"]
        flight_time += flown.wall_time_s
        count += 1
        if on_flown is not None:
            on_flown(count, len(spec.points))
    return StudyOutcome(total=len(spec.points), already=len(done), flown=len(jobs), failed_verdicts=failed,
                        wall_time_s=time.perf_counter() - start, flight_time_s=flight_time)
