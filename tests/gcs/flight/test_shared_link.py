"""Several vehicles on one ground-station link (one URL given for each): each binds to its own
autopilot, and a sender on another address claiming one of their ids is dropped, not heard."""
from __future__ import annotations

import asyncio
import contextlib

import pytest

from gcs.flight.fleet import Fleet
from gcs.flight.vehicle import NoHeartbeat
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.link import UdpLink, open_link
from tests.fleet_process import free_udp_base

ORIGIN = GeoPoint(53.567, 10.106, 10.0)


def _heartbeat(custom_mode: int = 0) -> M.MAVLink_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, custom_mode,
                                       M.MAV_STATE_STANDBY, 3)


@contextlib.asynccontextmanager
async def _autopilots(gcs_port: int, sysids: list[int], *, host: str = "127.0.0.1"):
    """Autopilots with ``sysids``, each on its own port, sending a HEARTBEAT to ``gcs_port`` every 20 ms."""
    links = []
    for sysid in sysids:
        link = await open_link(f"udpin:{host}:0", source_system=sysid, source_component=1)
        assert isinstance(link, UdpLink)
        link.add_destination("127.0.0.1", gcs_port)
        links.append(link)

    async def beat() -> None:
        while True:
            for link in links:
                link.send(_heartbeat())
            await asyncio.sleep(0.02)

    task = asyncio.get_running_loop().create_task(beat())
    try:
        yield links
    finally:
        task.cancel()
        for link in links:
            await link.aclose()


def test_vehicles_sharing_a_link_bind_to_distinct_autopilots_in_order_of_system_id():
    async def body() -> None:
        port = free_udp_base(1)
        url = f"udpin:127.0.0.1:{port}"
        async with _autopilots(port, [3, 1, 2]) as autopilots:
            async with await Fleet.connect([url] * 3, fleet_origin=ORIGIN, heartbeat_timeout_s=3.0) as fleet:
                assert [v.system_id for v in fleet] == [1, 2, 3]
                assert len({id(v.link) for v in fleet}) == 1
                async with _autopilots(port, [1], host="127.0.0.2") as impostor:
                    impostor[0].send(_heartbeat(custom_mode=66))
                    await asyncio.sleep(0.2)
                link = fleet[0].link
                assert link.stats.foreign_drops > 0
                assert fleet.drops() == {url: {"foreign": link.stats.foreign_drops, "implausible": 0}}
                assert fleet[0].custom_mode == 0
                assert set(link.peers) == {a.local_address for a in autopilots}

    asyncio.run(body())


def test_expected_system_ids_on_a_shared_link_and_too_few_autopilots():
    async def body() -> None:
        port = free_udp_base(1)
        url = f"udpin:127.0.0.1:{port}"
        async with _autopilots(port, [1, 3]):
            async with await Fleet.connect([url] * 2, fleet_origin=ORIGIN, expected_system_ids=[3, None],
                                           heartbeat_timeout_s=3.0) as fleet:
                assert [v.system_id for v in fleet] == [3, 1]
        port = free_udp_base(1)
        async with _autopilots(port, [1]):
            with pytest.raises(NoHeartbeat, match=r"2 vehicles share udpin:127\.0\.0\.1:\d+, but 1 autopilots answered"):
                await Fleet.connect([f"udpin:127.0.0.1:{port}"] * 2, fleet_origin=ORIGIN, heartbeat_timeout_s=0.5)

    asyncio.run(body())
