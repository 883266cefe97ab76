"""Shared pieces of the protocol tests: links that are always closed, message builders."""
from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

from protocol.dialect import mavlink
from protocol.link import Link, open_link

GCS_SYSTEM, GCS_COMPONENT = 255, 190
VEHICLE_SYSTEM, VEHICLE_COMPONENT = 1, 1

OpenLink = Callable[..., Awaitable[Link]]


@contextlib.asynccontextmanager
async def link_pool() -> AsyncIterator[OpenLink]:
    """Yield an ``open_link`` that remembers its links and closes them all on exit."""
    opened: list[Link] = []

    async def open_(url: str, **kwargs: Any) -> Link:
        kwargs.setdefault("source_system", GCS_SYSTEM)
        kwargs.setdefault("source_component", GCS_COMPONENT)
        link = await open_link(url, **kwargs)
        opened.append(link)
        return link

    try:
        yield open_
    finally:
        for link in opened:
            await link.aclose()


async def vehicle_and_gcs(open_: OpenLink, **vehicle_kwargs: Any) -> tuple[Link, Link]:
    """A udpin "vehicle" on a free port and a udpout "GCS" pointed at it."""
    vehicle = await open_(
        "udpin:127.0.0.1:0", source_system=VEHICLE_SYSTEM, source_component=VEHICLE_COMPONENT, **vehicle_kwargs
    )
    gcs = await open_(f"udpout:127.0.0.1:{vehicle.local_address[1]}")
    return vehicle, gcs


def heartbeat(custom_mode: int = 0) -> mavlink.MAVLink_heartbeat_message:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, custom_mode, mavlink.MAV_STATE_STANDBY, 3
    )


def of_type(name: str) -> Callable[[mavlink.MAVLink_message], bool]:
    return lambda msg: msg.get_type() == name


async def eventually(condition: Callable[[], bool], timeout_s: float = 1.0) -> None:
    """Poll ``condition`` until it holds, for state changes no message announces."""
    async with asyncio.timeout(timeout_s):
        while not condition():
            await asyncio.sleep(0.005)
