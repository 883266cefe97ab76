"""sitl_sim.parent_watch: the exit of a watched process is noticed, with a pidfd and without."""
from __future__ import annotations

import asyncio
import os
import subprocess

import pytest

from sitl_sim import parent_watch
from sitl_sim.cli import main

EXITS_AFTER_S = 0.3
NOTICED_WITHIN_S = 2.0  # the poll fallback's interval is 0.5 s


def _no_such_pid() -> int:
    pid = 4_000_000  # above the Linux maximum (2**22), and no other system's pids get near it
    assert not parent_watch.exists(pid)
    return pid


async def _watch_a_child(reap_in_thread: bool) -> bool:
    """Watch a child that exits after EXITS_AFTER_S; whether it had exited when the watch returned."""
    child = subprocess.Popen(["sleep", f"{EXITS_AFTER_S:g}"])
    # Without a pidfd a child of ours is seen to exit only once reaped (a zombie still exists).
    reaper = asyncio.create_task(asyncio.to_thread(child.wait)) if reap_in_thread else None
    try:
        await asyncio.wait_for(parent_watch.wait_for_exit(child.pid), EXITS_AFTER_S + NOTICED_WITHIN_S)
        return (child.poll() if reaper is None else child.returncode) is not None  # no waiting here
    finally:
        if reaper is not None:
            await reaper
        child.kill()
        child.wait()


@pytest.mark.skipif(not hasattr(os, "pidfd_open"), reason="no pidfd on this system")
def test_a_pidfd_notices_the_exit_of_an_unreaped_child():
    assert asyncio.run(_watch_a_child(reap_in_thread=False))


def test_without_a_pidfd_the_exit_is_polled(monkeypatch):
    monkeypatch.delattr(os, "pidfd_open", raising=False)
    assert asyncio.run(_watch_a_child(reap_in_thread=True))


def test_a_process_that_is_gone_already_returns_at_once():
    asyncio.run(asyncio.wait_for(parent_watch.wait_for_exit(_no_such_pid()), 1.0))


def test_sitl_fleet_refuses_a_parent_pid_that_does_not_exist(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--parent-pid", str(_no_such_pid())])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"no process {_no_such_pid()}" in err[0], err
