"""MAVSDK (the ``mavsdk`` wheel) as a ground station on a loopback sitl-fleet port."""
from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

STEP_TIMEOUT_S = 30.0


@contextlib.asynccontextmanager
async def mavsdk_autopilot(port: int) -> AsyncIterator[Any]:
    """MAVSDK as a ground station sending to 127.0.0.1:``port``, and the autopilot it found there."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=STEP_TIMEOUT_S)
        assert system is not None, f"no autopilot on port {port}"
        yield system
