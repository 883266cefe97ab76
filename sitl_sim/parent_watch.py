"""Notice that a process has exited (``sitl-fleet --parent-pid PID`` stops with it).

A fleet started by a ground station (``gcs demo``, ``gcs reproduce``) runs in its own session,
so that a Ctrl-C in the terminal reaches only the ground station, which lands the vehicles and
then stops the fleet. A ground station killed outright (SIGKILL, the OOM killer, a crashed
interpreter) stops nothing, so the fleet watches it itself.

Linux (5.3 on): a pidfd (``os.pidfd_open``) turns readable the moment the process exits,
zombie or reaped, and the event loop hears it at once. Elsewhere (macOS, the BSDs, older
kernels) the process is polled every :data:`POLL_INTERVAL_S`: a parent is gone once we were
reparented (``os.getppid()`` changed, which holds for a zombie parent too); any other process
once ``kill(pid, 0)`` finds no such process.

Not ``prctl(PR_SET_PDEATHSIG)``: it is Linux only, it fires when the *thread* that forked the
child exits rather than the process (a fleet started from a worker thread would stop with
the thread), and it needs a ``preexec_fn``, which is unsafe in a threaded parent.
"""
from __future__ import annotations

import asyncio
import os

POLL_INTERVAL_S = 0.5  # without pidfd: the fleet stops at most this long after the process


def exists(pid: int) -> bool:
    """Whether a process ``pid`` exists (a zombie counts), as far as ``kill(pid, 0)`` tells."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's: it exists
        return True
    return True


async def wait_for_exit(pid: int) -> None:
    """Return once process ``pid`` has exited (at once if there is none)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    except (AttributeError, OSError):  # no pidfd on this system
        await _poll(pid)
        return
    loop = asyncio.get_running_loop()
    exited = loop.create_future()
    loop.add_reader(fd, lambda: exited.done() or exited.set_result(None))
    try:
        await exited
    finally:
        loop.remove_reader(fd)
        os.close(fd)


async def _poll(pid: int) -> None:
    parent = os.getppid() == pid
    while (os.getppid() == pid) if parent else exists(pid):
        await asyncio.sleep(POLL_INTERVAL_S)
