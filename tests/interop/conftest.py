"""Standard MAVLink clients (MAVSDK, MAVProxy, a QGroundControl-like sequence) against ``sitl-fleet``.

The loopback fixtures of :mod:`tests.integration.conftest` start and reap the processes.
"""
from __future__ import annotations

import contextlib
import random
import socket

from tests.integration.conftest import gcs, processes, sitl  # noqa: F401  (fixtures)

PORT_ATTEMPTS = 50


def free_tcp_base(count: int) -> int:
    """A base port with ``count`` consecutive free TCP ports on 127.0.0.1 (probed by binding)."""
    for _ in range(PORT_ATTEMPTS):
        base = random.randrange(20000, 60000 - count)
        with contextlib.ExitStack() as stack:
            try:
                for port in range(base, base + count):
                    sock = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_STREAM))
                    sock.bind(("127.0.0.1", port))
            except OSError:
                continue
            return base
    raise RuntimeError("no free TCP port range found")
