"""No orphans (issue 16 item 6): however ``gcs demo`` ends, its ``sitl-fleet`` is gone within seconds.

Each test starts a real ``gcs demo`` (paper-case1, one PX4 vehicle at 5x, a formation far
longer than the test), waits until the formation flies, ends the demo one way and asserts that
the fleet process it started no longer exists. Ctrl-C, SIGTERM and a closed terminal (the
demo's controlling pty hung up, which sends it SIGHUP) land the vehicle, then stop the fleet;
SIGKILL stops nothing, and the fleet must notice by itself (``sitl-fleet --parent-pid``).
The fleet runs in its own session, so none of these signals reach it directly.

Linux only: the fleet's pid is found among the demo's children in /proc.
"""
from __future__ import annotations

import fcntl
import os
import queue
import signal
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.cli.output import EXIT_INTERRUPTED

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the fleet's pid in /proc")

DEMO = ("demo", "--scenario", "paper-case1", "--duration", "600", "--speedup", "5")
FORMATION_TIMEOUT_S = 120.0  # wall time to the formation: the first start compiles the physics
LANDED_TIMEOUT_S = 60.0  # from the signal to the demo's exit: the vehicle lands first (10 m at 5x)
FLEET_GONE_S = 5.0  # "within a few seconds", on a busy machine


def _state(pid: int) -> str | None:
    """The process's state letter from /proc (Z: a zombie), None once it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return stat.rsplit(")", 1)[1].split()[0]


def _gone(pid: int) -> bool:
    return _state(pid) in (None, "Z")  # a zombie is dead; only its exit status waits for its parent


def _fleet_of(demo_pid: int) -> int:
    """The pid of the ``python -m sitl_sim`` child of ``demo_pid``."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except (FileNotFoundError, ProcessLookupError, IndexError, ValueError):
            continue
        if ppid == demo_pid and b"sitl_sim" in argv:
            return int(entry.name)
    raise AssertionError(f"gcs demo (pid {demo_pid}) has no sitl-fleet child")


class Demo:
    """A running ``gcs demo`` whose stdout (status lines: not a terminal) is read by a thread."""

    def __init__(self, tmp_path: Path, **popen: Any) -> None:
        self.stderr_path = tmp_path / "demo.err"
        self.process = subprocess.Popen([sys.executable, "-m", "gcs", *DEMO], stdout=subprocess.PIPE,
                                        stderr=self.stderr_path.open("w"), text=True, **popen)
        self.lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.fleet_pid: int | None = None

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def wait_for_formation(self) -> int:
        """Wait for the first status line of the formation; returns the fleet's pid."""
        deadline = time.monotonic() + FORMATION_TIMEOUT_S
        while True:
            line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            assert line is not None, f"gcs demo ended before the formation: {self.stderr_path.read_text()}"
            if line.startswith("formation"):
                break
        self.fleet_pid = _fleet_of(self.process.pid)
        return self.fleet_pid

    def stop(self) -> None:
        """Kill whatever is left (the demo, and a fleet that outlived it)."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        if self.fleet_pid is not None and not _gone(self.fleet_pid):
            os.kill(self.fleet_pid, signal.SIGKILL)


@pytest.fixture
def demos(tmp_path: Path) -> Iterator[list[Demo]]:
    started: list[Demo] = []
    try:
        yield started
    finally:
        for demo in started:
            demo.stop()


def _gone_within(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not _gone(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def _assert_landed_and_stopped(demo: Demo, fleet_pid: int) -> None:
    code = demo.process.wait(timeout=LANDED_TIMEOUT_S)
    stderr = demo.stderr_path.read_text()
    assert code == EXIT_INTERRUPTED, stderr
    assert "interrupted; vehicles landed" in stderr
    assert _gone_within(fleet_pid, FLEET_GONE_S), f"sitl-fleet (pid {fleet_pid}) outlived gcs demo"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_signal_lands_the_vehicles_and_stops_the_fleet(demos, tmp_path, sig):
    demo = Demo(tmp_path)
    demos.append(demo)
    fleet_pid = demo.wait_for_formation()
    demo.process.send_signal(sig)
    _assert_landed_and_stopped(demo, fleet_pid)


def test_a_closed_terminal_lands_the_vehicles_and_stops_the_fleet(demos, tmp_path):
    master, slave = os.openpty()

    def controlling_terminal() -> None:  # in the child: the pty becomes its terminal, as a shell's job's
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    try:
        demo = Demo(tmp_path, stdin=slave, start_new_session=True, preexec_fn=controlling_terminal)
    finally:
        os.close(slave)
    demos.append(demo)
    try:
        fleet_pid = demo.wait_for_formation()
    finally:
        os.close(master)  # the terminal window closes: the kernel hangs up the pty and sends SIGHUP
    _assert_landed_and_stopped(demo, fleet_pid)


def test_a_killed_demo_leaves_no_fleet_behind(demos, tmp_path):
    demo = Demo(tmp_path)
    demos.append(demo)
    fleet_pid = demo.wait_for_formation()
    demo.process.kill()
    demo.process.wait()
    assert _gone_within(fleet_pid, FLEET_GONE_S), f"sitl-fleet (pid {fleet_pid}) outlived a killed gcs demo"
