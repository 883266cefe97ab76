"""The cost benchmark at tiny size: sitl-fleet, and real ArduCopter and PX4 where they are found.

A firmware whose launcher is not found (``FORMATION_ARDUCOPTER`` / ``FORMATION_PX4``, else
``../shared/peers``) skips its test, saying where it looked.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest

from benchmarks import autopilot_cost
from benchmarks.autopilot_cost import AutopilotCostError, Run, RunCost, measure_run, tree_cpu_s
from benchmarks.common import CLOCK_TICKS_PER_S
from benchmarks.peers import PeerNotFound, find_launcher

WINDOW_S = 2.0
REPEATS = 2
BUSY = "import time\nend = time.process_time() + {s}\nwhile time.process_time() < end: pass\n"


def _launcher_or_skip(family: str) -> None:
    try:
        find_launcher(family)  # type: ignore[arg-type]
    except PeerNotFound as exc:
        pytest.skip(str(exc))


def _assert_sane(cost: RunCost, *, cores_per_vehicle_at_most: float) -> None:
    """Every window: positive, finite, per vehicle; its figures consistent with each other."""
    run = cost.run
    assert len(cost.windows) == REPEATS
    for w in cost.windows:
        assert len(w.sim_s) == run.count
        # Each vehicle's own clock advanced the window, in seconds (more when the ground station was starved);
        # a clock read as a sum of its steps may fall short of it by rounding (1.9999999999999982 for 2 s).
        assert all(WINDOW_S - 1e-9 <= s < 3 * WINDOW_S for s in w.sim_s), w.sim_s
        assert w.wall_s > 0 and w.cpu_s > 0
        per_vehicle = w.cpu_per_vehicle_sim_s
        assert math.isfinite(per_vehicle) and 0 < per_vehicle < cores_per_vehicle_at_most
        assert per_vehicle == pytest.approx(w.cpu_s / (run.count * sum(w.sim_s) / len(w.sim_s)))
        assert 0 < w.cores <= os.cpu_count()
        assert 0 < w.slowest_speed < 2 * run.speedup  # loose: a short window, timed by a process that may wait
        assert math.isfinite(w.client_cpu_per_vehicle_sim_s) and w.client_cpu_per_vehicle_sim_s >= 0
        # The machine's busy time is read from /proc/stat, which the kernel samples by ticks, while each
        # process's is accounted exactly: a process that wakes on a timer in step with the tick can be
        # missed by most samples (seen: ArduCopter SITL, 0.03 s counted of 0.099 s run in a 2 s window),
        # so it bounds the machine's time only from above.
        assert 0 <= w.machine_cpu_s <= w.wall_s * os.cpu_count() + 5 / CLOCK_TICKS_PER_S
        assert 0 <= w.other_cores <= os.cpu_count()


def test_a_run_is_written_kind_count_x_speedup() -> None:
    assert Run.parse("arducopter:3x4") == Run("arducopter", 3, 4.0)
    assert str(Run.parse("sitl-px4:250x1")) == "sitl-px4:250x1"
    for bad in ("arducopter:3", "arducopter:0x1", "px4:1x0", "px4:1xinf", "gazebo:1x1", "px4:ax1"):
        with pytest.raises(ValueError, match="KIND"):
            Run.parse(bad)


def test_the_tree_counts_a_child_that_ran_and_exited_and_one_still_running() -> None:
    script = (f"{sys.executable} -c '{BUSY.format(s=0.3)}'; "
              f"{sys.executable} -c '{BUSY.format(s=0.3)}\nimport time; time.sleep(30)' & wait")
    shell = subprocess.Popen(["sh", "-c", script], start_new_session=True)
    try:
        deadline = time.monotonic() + 20.0
        while tree_cpu_s([shell.pid]) < 0.55 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert tree_cpu_s([shell.pid]) >= 0.55  # the shell itself spends next to nothing
    finally:
        os.killpg(shell.pid, signal.SIGKILL)  # its own session: the shell and its children only
        shell.wait()
    with pytest.raises(AutopilotCostError, match="gone"):
        tree_cpu_s([shell.pid])


def test_sitl_fleet_costs_a_positive_finite_figure_per_vehicle() -> None:
    cost = measure_run(Run("sitl-px4", 2, 4.0), window_s=WINDOW_S, repeats=REPEATS)
    _assert_sane(cost, cores_per_vehicle_at_most=0.5)


def test_arducopter_costs_a_positive_finite_figure_per_vehicle() -> None:
    _launcher_or_skip("arducopter")
    cost = measure_run(Run("arducopter", 1, 4.0), window_s=WINDOW_S, repeats=REPEATS)
    _assert_sane(cost, cores_per_vehicle_at_most=0.5)


def test_px4_costs_a_positive_finite_figure_per_vehicle() -> None:
    _launcher_or_skip("px4")
    cost = measure_run(Run("px4", 1, 4.0), window_s=WINDOW_S, repeats=REPEATS)
    _assert_sane(cost, cores_per_vehicle_at_most=1.0)


def test_a_missing_firmware_is_a_row_without_figures_and_a_note_saying_why(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setenv("FORMATION_PX4", str(tmp_path / "nowhere"))
    assert autopilot_cost.main(["--runs", "px4:1x1", "--window", "1", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "CPU-s/vehicle/sim-s" in out
    row = next(line for line in out.splitlines() if line.strip().startswith("PX4 SIH"))
    assert row.split()[-5:] == ["—"] * 5
    assert "px4:1x1: not measured: px4 SITL not found" in out
