"""Fixtures that start real ArduCopter and PX4 SITL (``benchmarks.peers``) and always stop them.

``arducopter(count, homes=..., sysids=..., speedup=...)`` and ``px4(count, homes=..., speed=...)``
start instances on free ports and instance numbers, each in its own temporary folder, and
return their :class:`~benchmarks.peers.Peer` records; every instance a test started is
stopped when it ends, passed, failed or interrupted. A test that asks for a family whose
launcher is not found (``FORMATION_ARDUCOPTER`` / ``FORMATION_PX4``, else ``../shared/peers``)
is skipped, the reason naming where it looked.

The ``async def`` tests of this package run in a fresh event loop each, bounded by their
``async_timeout_s`` mark (default :data:`ASYNC_TEST_TIMEOUT_S`).
"""
from __future__ import annotations

import asyncio
import functools
import inspect
from collections.abc import Callable, Iterator

import pytest

from benchmarks.peers import Peer, PeerNotFound, PeerSet, find_launcher

ASYNC_TEST_TIMEOUT_S = 20.0


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem: pytest.Function) -> bool | None:
    if not inspect.iscoroutinefunction(pyfuncitem.obj):
        return None
    kwargs = {name: pyfuncitem.funcargs[name] for name in pyfuncitem._fixtureinfo.argnames}
    mark = pyfuncitem.get_closest_marker("async_timeout_s")
    timeout_s = mark.args[0] if mark else ASYNC_TEST_TIMEOUT_S

    async def run() -> None:
        async with asyncio.timeout(timeout_s):
            await pyfuncitem.obj(**kwargs)

    asyncio.run(run())
    return True


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "async_timeout_s(seconds): wall-time bound of an async peer test")


@pytest.fixture
def peer_set() -> Iterator[PeerSet]:
    """The instances of one test; all stopped (SIGTERM to the group, then SIGKILL) after it."""
    with PeerSet() as peers:
        yield peers


def _launcher_or_skip(family: str) -> None:
    try:
        find_launcher(family)  # type: ignore[arg-type]
    except PeerNotFound as exc:
        pytest.skip(str(exc))


@pytest.fixture
def arducopter(peer_set: PeerSet) -> Callable[..., list[Peer]]:
    """``arducopter(count=1, *, homes=None, sysids=None, speedup=1.0, defaults=())``: ArduCopter SITL."""
    _launcher_or_skip("arducopter")
    return functools.partial(peer_set.arducopter)


@pytest.fixture
def px4(peer_set: PeerSet) -> Callable[..., list[Peer]]:
    """``px4(count=1, *, homes=None, speed=1.0, params=None)``: PX4 SITL with SIH; sysid = instance + 1."""
    _launcher_or_skip("px4")
    return functools.partial(peer_set.px4)
