"""The sharded set-up across network namespaces (needs root and ``ip netns``; skipped otherwise)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from benchmarks.netns_shards import UNAVAILABLE


def _netns_usable() -> bool:
    if shutil.which("ip") is None or os.geteuid() != 0:
        return False
    name = f"fm-probe-{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True).returncode == 0
    if made:
        subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return made


@pytest.mark.slow
@pytest.mark.skipif(not _netns_usable(), reason="needs root and a working 'ip netns'")
def test_two_shards_in_two_namespaces_fly_one_formation_and_leave_nothing_behind():
    before = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    result = subprocess.run([sys.executable, "-m", "benchmarks.netns_shards", "--count", "4", "--duration", "4",
                             "--speedup", "5"], capture_output=True, text=True, timeout=300)
    assert result.returncode != UNAVAILABLE, result.stderr
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "udp 10.213.0.2:14540" in result.stdout and "udp 10.213.0.6:14540" in result.stdout
    assert "4 vehicle(s) over MAVLink" in result.stdout
    assert result.stdout.count("setpoints to 2/2 vehicles") == 2
    assert subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout == before
