"""Fly many offline flights at once: one after another, on local worker processes, or on a Dask cluster.

A :class:`Job` is a scenario and how to fly it; :func:`fly_job` flies one (a top-level function,
so worker processes and Dask workers can be handed it by pickling). :func:`open_runner` gives a
:class:`Runner` whose :meth:`Runner.fly` yields each job's result as it finishes, in any order:

* ``workers=1``: in this process, one after another (no pool to start);
* ``workers=N``: N local worker processes (``spawn``ed, so each loads numpy and the compiled
  kernels once for all its jobs);
* ``scheduler="tcp://HOST:8786"``: the workers of a running Dask scheduler
  (``dask scheduler`` and ``dask worker tcp://HOST:8786`` on each machine, every worker with
  this package installed). A job carries its scenario, not a file name, so workers need no copy
  of the scenario files.

Offline flights are deterministic, so a job flies the same wherever it runs.
"""
from __future__ import annotations

import abc
import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from gcs.defaults import DEFAULT_RATE_HZ, Model
from gcs.offline.simulate import simulate
from gcs.scenarios.scenario import Scenario


class RunnerError(RuntimeError):
    """The workers cannot be reached or started; one line."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Job:
    """One offline flight: ``key`` names it in the results."""

    key: str
    scenario: Scenario
    model: Model
    duration_s: float | None = None
    rate_hz: float = DEFAULT_RATE_HZ


@dataclass(frozen=True, kw_only=True)
class Flown:
    """A job's result: its key, the flight's metrics (:mod:`gcs.record.metrics`) and its own wall time, s."""

    key: str
    metrics: dict[str, Any]
    wall_time_s: float


def fly_job(job: Job) -> Flown:
    """Fly ``job`` offline (:func:`gcs.offline.simulate.simulate`)."""
    result = simulate(job.scenario, duration_s=job.duration_s, model=job.model, rate_hz=job.rate_hz)
    return Flown(key=job.key, metrics=result.metrics, wall_time_s=result.wall_time_s)


def default_workers() -> int:
    """One worker per core this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class Runner(abc.ABC):
    """Where jobs fly; a context manager that releases its workers on exit."""

    description: str

    @abc.abstractmethod
    def fly(self, jobs: Sequence[Job]) -> Iterator[Flown]:
        """Each job's result as it finishes; leaving the iterator early cancels the rest."""

    def close(self) -> None:
        """Release the workers."""

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialRunner(Runner):
    """In this process, one job after another."""

    description = "one after another in this process"

    def fly(self, jobs: Sequence[Job]) -> Iterator[Flown]:
        for job in jobs:
            yield fly_job(job)


class ProcessRunner(Runner):
    """``workers`` local worker processes."""

    def __init__(self, workers: int) -> None:
        self.description = f"{workers} local worker processes"
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    def fly(self, jobs: Sequence[Job]) -> Iterator[Flown]:
        pending: set[Future[Flown]] = {self._pool.submit(fly_job, job) for job in jobs}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskRunner(Runner):
    """The workers of the Dask scheduler at ``address``."""

    def __init__(self, address: str, *, timeout_s: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise RunnerError(f"--scheduler needs Dask's distributed package (pip install 'dask[distributed]'): "
                              f"{exc}") from None
        try:
            self._client = Client(address, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise RunnerError(f"cannot reach the Dask scheduler at {address}: {' '.join(str(exc).split())}") from None
        workers = len(self._client.scheduler_info().get("workers", {}))
        self.description = f"the Dask scheduler at {address} ({workers} workers)"

    def fly(self, jobs: Sequence[Job]) -> Iterator[Flown]:
        from distributed import as_completed
        futures = self._client.map(fly_job, list(jobs), key=[f"fly-{job.key}" for job in jobs], pure=False)
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            self._client.cancel(futures)

    def close(self) -> None:
        self._client.close()


def open_runner(*, workers: int | None = None, scheduler: str | None = None) -> Runner:
    """The runner for ``scheduler`` (a Dask address) or ``workers`` local processes (default: one per core;
    1: in this process).

    Raises:
        RunnerError: the scheduler cannot be reached, or ``workers`` is not positive.
    """
    if scheduler is not None:
        return DaskRunner(scheduler)
    count = default_workers() if workers is None else workers
    if count < 1:
        raise RunnerError(f"workers must be at least 1, got {count}")
    return SerialRunner() if count == 1 else ProcessRunner(count)
