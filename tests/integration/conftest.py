"""Loopback flights: ``sitl-fleet`` and ``gcs run`` as real subprocesses on 127.0.0.1.

Every process started here is reaped by a finalizer (terminate, wait, kill), also when the
test fails. Ports come from :func:`tests.fleet_process.free_udp_base` (bind probes).
"""
from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from benchmarks.common import REAP_TIMEOUT_S, reap
from tests.fleet_process import free_udp_base



@dataclass
class Sitl:
    """A running sitl-fleet: its process and the UDP port of vehicle 0."""

    process: subprocess.Popen[str]
    base_port: int


@dataclass
class GcsRun:
    """A finished ``gcs`` subprocess: exit code, output and the metrics it wrote (if any)."""

    returncode: int
    stdout: str
    stderr: str
    metrics: dict[str, Any] | None


@pytest.fixture
def processes() -> Iterator[list[subprocess.Popen[Any]]]:
    """A list to register subprocesses in; all of them are reaped after the test."""
    started: list[subprocess.Popen[Any]] = []
    try:
        yield started
    finally:
        for process in reversed(started):
            reap(process)


def start_sitl(processes: list[subprocess.Popen[Any]], tmp_path: Path, *args: str, count: int) -> Sitl:
    """``python -m sitl_sim --base-port B ARGS``, waited for until it announces the fleet."""
    base = free_udp_base(count)
    stderr = (tmp_path / f"sitl-{base}.err").open("w")
    process = subprocess.Popen([sys.executable, "-m", "sitl_sim", "--base-port", str(base), *args],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=stderr, text=True)
    processes.append(process)
    assert process.stdout is not None
    while True:
        line = process.stdout.readline()
        if not line:
            process.wait(REAP_TIMEOUT_S)
            raise RuntimeError(f"sitl-fleet exited with {process.returncode}: "
                               f"{(tmp_path / f'sitl-{base}.err').read_text()}")
        if line.startswith("sitl-fleet:"):
            break
    # Nothing more is read from stdout; the fleet prints nothing after its banner.
    return Sitl(process=process, base_port=base)


def run_gcs(processes: list[subprocess.Popen[Any]], tmp_path: Path, *args: str, timeout_s: float,
            metrics_name: str | None = "metrics.json") -> GcsRun:
    """``python -m gcs ARGS [--metrics-json PATH]`` to completion."""
    argv = [sys.executable, "-m", "gcs", *args]
    path = tmp_path / metrics_name if metrics_name is not None else None
    if path is not None:
        argv += ["--metrics-json", str(path)]
    process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    processes.append(process)
    stdout, stderr = process.communicate(timeout=timeout_s)
    metrics = json.loads(path.read_text()) if path is not None and path.exists() else None
    return GcsRun(returncode=process.returncode, stdout=stdout, stderr=stderr, metrics=metrics)


@pytest.fixture
def sitl(processes: list[subprocess.Popen[Any]], tmp_path: Path) -> Callable[..., Sitl]:
    """``sitl(*args, count=N)`` starts a fleet that is reaped after the test."""
    return lambda *args, count: start_sitl(processes, tmp_path, *args, count=count)


@pytest.fixture
def gcs(processes: list[subprocess.Popen[Any]], tmp_path: Path) -> Callable[..., GcsRun]:
    """``gcs(*args, timeout_s=S)`` runs the ground station to completion."""
    return lambda *args, timeout_s, metrics_name="metrics.json": run_gcs(
        processes, tmp_path, *args, timeout_s=timeout_s, metrics_name=metrics_name)
