"""An asyncio event loop that polls its sockets for a while before it sleeps (``--busy-poll``).

``sitl-fleet --lockstep`` and ``gcs run`` on one machine take turns: each waits, typically
under a millisecond, for the other's datagrams. A process that sleeps in ``epoll_wait`` for
that long lets its core idle, and on a virtual machine an idle virtual CPU is halted: the
datagram that ends the wait then takes tens of microseconds to wake it, and it resumes on
cold caches. Polling instead (``epoll_wait`` with a zero timeout, as Linux's
``net.core.busy_poll`` does in the kernel) keeps the core running and answers at once, at the
price of that core. Measured here: the messages alone of a seven-vehicle lock-step period
(``python -m benchmarks.mavlink``'s exchange floor) 13 % faster, the whole paper-seven-continuous
flight 20-30 % (``python -m benchmarks.speedup``): a process that has not slept also runs its
own code faster.

The poll is bounded: :class:`BusyPollSelector` polls for at most ``spin_s`` of wall time per
wait (never past the loop's next timer), then sleeps for the rest of it as usual, so a
process with nothing to do (a fleet whose ground station has gone) does not keep a core.
The loop's semantics are asyncio's own: only how the selector waits differs.
"""
from __future__ import annotations

import asyncio
import selectors
import time
from collections.abc import Coroutine
from typing import Any, TypeVar

from protocol.defaults import DEFAULT_SPIN_S

T = TypeVar("T")


class BusyPollSelector(selectors.DefaultSelector):  # type: ignore[misc, valid-type]
    """The platform's default selector, polling for up to ``spin_s`` before each blocking wait.

    Args:
        spin_s: wall seconds to poll before sleeping, per wait.
    """

    def __init__(self, spin_s: float = DEFAULT_SPIN_S) -> None:
        if not spin_s > 0:
            raise ValueError(f"spin_s must be positive, got {spin_s!r}")
        super().__init__()
        self.spin_s = spin_s

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        if timeout is not None and timeout <= 0:
            return super().select(0)
        start = time.monotonic()
        spin_until = start + (self.spin_s if timeout is None else min(timeout, self.spin_s))
        poll = super().select
        while True:
            ready = poll(0)
            if ready:
                return ready
            now = time.monotonic()
            if now >= spin_until:
                break
        return poll(None if timeout is None else max(0.0, timeout - (now - start)))


def run(main: Coroutine[Any, Any, T], *, busy_poll: bool, spin_s: float = DEFAULT_SPIN_S) -> T:
    """``asyncio.run(main)``, on a loop with a :class:`BusyPollSelector` if ``busy_poll``."""
    factory = (lambda: asyncio.SelectorEventLoop(BusyPollSelector(spin_s))) if busy_poll else None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(main)
