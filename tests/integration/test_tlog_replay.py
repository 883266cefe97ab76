"""A recorded loopback flight: ``sitl-fleet --tlog`` and ``gcs run --tlog`` as subprocesses.

Both logs parse with pymavlink's own tlog reader; the ground station's log replays to the
live run's metrics, and a truncated copy replays up to the cut and says where it stopped.

Tolerance of the replay: none beyond float noise. The replay feeds the recorded packets to
the same Vehicle, FormationSampler and MetricsRecorder code at the recorded tick marks, i.e.
at the same points of the packet stream the live run sampled, so every number is computed
from identical inputs; ``rel=1e-12`` only guards the JSON round trip.
"""
from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from gcs.cli.main import main
from protocol.tlog import read_tlog
from tests.fleet_process import GCS_RUN_TIMEOUT_S
from benchmarks.common import reap
from tests.integration.conftest import run_gcs, start_sitl

pytestmark = pytest.mark.slow  # a loopback flight, 10-20 s

SCENARIO = "paper-three-continuous"
SPEEDUP = "10"  # at 20 a loaded machine can starve the GCS past the 1 s offboard-loss failsafe
DURATION_S = 20.0
RATE_HZ = 20
# What only the live run knows: its links, the frames they dropped (never in the log), its
# releases, the time it planned to fly and its lag; so the replay's verdict judges fewer checks
# (compared on its own below).
LIVE_ONLY = {"links", "drops", "released", "planned_time_s", "lag", "verdict"}


@dataclass
class Recorded:
    """The flight's logs and its live metrics."""

    tmp: Path
    metrics: dict[str, Any]
    gcs_tlog: Path
    sitl_tlog: Path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Recorded]:
    tmp = tmp_path_factory.mktemp("tlog")
    started: list[Any] = []
    try:
        sitl = start_sitl(started, tmp, "--scenario", SCENARIO, "--speedup", SPEEDUP, "--tlog", str(tmp / "sitl.tlog"),
                          count=3)
        flight = run_gcs(started, tmp, "run", SCENARIO, "--base-port", str(sitl.base_port), "--duration",
                         f"{DURATION_S:g}", "--no-dashboard", "--tlog", str(tmp / "run.tlog"),
                         timeout_s=GCS_RUN_TIMEOUT_S, metrics_name="live.json")
        assert flight.returncode == 0, flight.stderr
        assert flight.metrics is not None
        assert f"tlog: {tmp / 'run.tlog'}" in flight.stdout
        reap(sitl.process)  # SIGTERM: the fleet stops and flushes its log
        yield Recorded(tmp=tmp, metrics=flight.metrics, gcs_tlog=tmp / "run.tlog", sitl_tlog=tmp / "sitl.tlog")
    finally:
        for process in reversed(started):
            reap(process)


def _pymavlink_messages(path: Path) -> list[Any]:
    log = mavutil.mavlink_connection(str(path))
    messages = []
    while (msg := log.recv_match()) is not None:
        messages.append(msg)
    return messages


def test_gcs_log_parses_with_pymavlink(recorded):
    messages = _pymavlink_messages(recorded.gcs_tlog)
    assert len(messages) == sum(1 for _ in read_tlog(recorded.gcs_tlog))
    by_source = Counter((m.get_srcSystem(), m.get_type()) for m in messages)
    for sysid in (1, 2, 3):
        assert by_source[(sysid, "HEARTBEAT")] > 0 and by_source[(sysid, "LOCAL_POSITION_NED")] > 100
        assert by_source[(sysid, "GPS_GLOBAL_ORIGIN")] > 0 and by_source[(sysid, "ATTITUDE")] > 50
    setpoints = Counter(m.target_system for m in messages
                        if m.get_srcSystem() == 255 and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    assert min(setpoints[s] for s in (1, 2, 3)) >= DURATION_S * RATE_HZ
    ticks = [m.value for m in messages if m.get_type() == "NAMED_VALUE_INT" and m.name == "fm_tick"]
    assert ticks == list(range(int(DURATION_S * RATE_HZ) + 1))
    stamps = [m._timestamp for m in messages]
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] < GCS_RUN_TIMEOUT_S


def test_sitl_log_parses_with_pymavlink(recorded):
    log = mavutil.mavlink_connection(str(recorded.sitl_tlog))
    wanted = {(sysid, kind) for sysid in (1, 2, 3) for kind in ("HEARTBEAT", "LOCAL_POSITION_NED", "SYS_STATUS")}
    wanted |= {(255, "SET_POSITION_TARGET_LOCAL_NED"), (255, "COMMAND_LONG")}
    while wanted and (msg := log.recv_match()) is not None:  # the whole log is large: stop when all were seen
        wanted.discard((msg.get_srcSystem(), msg.get_type()))
    assert not wanted


def _assert_same_metrics(replayed: dict[str, Any], live: dict[str, Any]) -> None:
    for key, value in live.items():
        if key in LIVE_ONLY:
            continue
        if isinstance(value, float):
            assert replayed[key] == pytest.approx(value, rel=1e-12), key
        else:
            assert replayed[key] == value, key


def test_replay_gives_the_live_metrics(recorded, capsys):
    out = recorded.tmp / "replayed.json"
    assert main(["replay", str(recorded.gcs_tlog), "--metrics-json", str(out)]) == 0
    assert "closest pair" in capsys.readouterr().out
    replayed = json.loads(out.read_text())
    _assert_same_metrics(replayed, recorded.metrics)
    assert replayed["sim_time_s"] == pytest.approx(DURATION_S)
    live_checks = recorded.metrics["verdict"]["checks"]
    assert set(replayed["verdict"]["checks"]) == {"safety_distance", "obstacle_clearance", "none_lost"}
    for name, check in replayed["verdict"]["checks"].items():
        assert check == live_checks[name], name


def test_truncated_log_replays_up_to_the_cut_and_says_where(recorded, capsys):
    data = recorded.gcs_tlog.read_bytes()
    cut = len(data) * 6 // 10
    offsets = [r.offset for r in read_tlog(recorded.gcs_tlog)] + [len(data)]
    damaged_at = max(o for o in offsets if o < cut)  # the record the cut goes through
    truncated = recorded.tmp / "cut.tlog"
    truncated.write_bytes(data[:cut])
    out = recorded.tmp / "cut.json"
    assert main(["replay", str(truncated), "--metrics-json", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"truncated record at byte offset {damaged_at}" in err and "replayed up to there" in err
    partial = json.loads(out.read_text())
    assert 0.0 < partial["sim_time_s"] < DURATION_S
    whole = recorded.metrics["trajectory"]
    assert partial["trajectory"][:-1] == whole[:len(partial["trajectory"]) - 1]

