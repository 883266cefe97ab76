"""Several vehicles on one ground-station link: each binds to its own autopilot, in ascending system
id or as named; a sender on another address claiming one of their ids is dropped, not heard; two
autopilots with one id stop the start; those not flown are listed once and left alone."""
from __future__ import annotations

import asyncio
import contextlib

import pytest

from gcs.flight.fleet import Fleet
from gcs.flight.vehicle import DuplicateSystemId, NoHeartbeat
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.link import UdpLink, open_link
from tests.fleet_process import free_udp_base

ORIGIN = GeoPoint(53.567, 10.106, 10.0)


def _heartbeat(custom_mode: int = 0) -> M.MAVLink_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, custom_mode,
                                       M.MAV_STATE_STANDBY, 3)


@contextlib.asynccontextmanager
async def _autopilots(gcs_port: int, sysids: list[int], *, host: str = "127.0.0.1", component: int = 1):
    """Autopilots with ``sysids``, each on its own port, sending a HEARTBEAT to ``gcs_port`` every 20 ms."""
    links = []
    for sysid in sysids:
        link = await open_link(f"udpin:{host}:0", source_system=sysid, source_component=component)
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


def test_one_url_carries_the_whole_fleet_and_the_autopilots_not_flown_are_listed_once(caplog):
    async def body() -> None:
        port = free_udp_base(1)
        url = f"udpin:127.0.0.1:{port}"
        async with _autopilots(port, [3, 9, 1, 2]):
            async with await Fleet.connect([url], vehicle_count=3, fleet_origin=ORIGIN,
                                           heartbeat_timeout_s=3.0) as fleet:
                await asyncio.sleep(0.1)  # every autopilot heard again, several times
                assert [v.system_id for v in fleet] == [1, 2, 3]
                others = fleet.other_systems()
                assert [(o.heard.system_id, o.late) for o in others] == [(9, False)]
                seen = []
                fleet.watch_others(lambda network, msg: seen.append((network, msg.get_srcSystem())))
                async with _autopilots(port, [12]):  # after the start: reported, not flown
                    await asyncio.sleep(0.2)
                assert ("", 9) in seen and ("", 12) in seen and not {s for _, s in seen} & {1, 2, 3}
                assert [(o.heard.system_id, o.late) for o in fleet.other_systems()] == [(9, False), (12, True)]
                assert fleet.other_systems()[1].messages["HEARTBEAT"].get_srcSystem() == 12
                assert len(fleet) == 3

    with caplog.at_level("WARNING", logger="gcs.flight.link_router"):
        asyncio.run(body())
    said = [r.getMessage() for r in caplog.records]
    assert sum("system 9 " in line and "not one of the scenario's vehicles: left alone" in line for line in said) == 1
    assert sum("system 12 " in line and "appeared after the vehicles were assigned: not flown" in line
               for line in said) == 1


def test_named_vehicles_across_a_shared_and_a_single_link():
    async def body() -> None:
        shared_port, single_port = free_udp_base(1), free_udp_base(1)
        shared, single = f"udpin:127.0.0.1:{shared_port}", f"udpin:127.0.0.1:{single_port}"
        async with _autopilots(shared_port, [1, 2, 5]), _autopilots(single_port, [7]):
            async with await Fleet.connect([shared, single], vehicle_count=3, fleet_origin=ORIGIN,
                                           heartbeat_timeout_s=3.0) as fleet:
                assert [(v.system_id, v.url) for v in fleet] == [(1, shared), (2, shared), (5, shared)]
            async with await Fleet.connect([shared, single], vehicle_ids=[("", 7), ("", 2)], fleet_origin=ORIGIN,
                                           heartbeat_timeout_s=3.0) as fleet:
                assert [(v.system_id, v.url) for v in fleet] == [(7, single), (2, shared)]
                assert [o.heard.system_id for o in fleet.other_systems()] == [1, 5]
            with pytest.raises(NoHeartbeat, match=r"^no heartbeat from system 4 \(--vehicles\) on .* within 0\.5 s "
                                                  r"\(heard system "):
                await Fleet.connect([shared, single], vehicle_ids=[("", 4)], fleet_origin=ORIGIN,
                                    heartbeat_timeout_s=0.5)

    asyncio.run(body())


def test_two_networks_each_with_its_own_system_ids():
    async def body() -> None:
        north_port, south_port = free_udp_base(1), free_udp_base(1)
        north, south = f"udpin:127.0.0.1:{north_port}", f"udpin:127.0.0.1:{south_port}"
        async with _autopilots(north_port, [2, 1]), _autopilots(south_port, [1, 2]):
            async with await Fleet.connect([south, north], networks=["south", "north"], vehicle_count=4,
                                           fleet_origin=ORIGIN, heartbeat_timeout_s=3.0) as fleet:
                assert [(v.network, v.system_id) for v in fleet] == [("south", 1), ("south", 2), ("north", 1),
                                                                      ("north", 2)]
                assert fleet.index_of(1, "north") == 2 and fleet.index_of(2) == 1
                assert fleet[2].name == f"{north} (network north, system 1)"

    asyncio.run(body())


def test_two_autopilots_answering_with_one_system_id_stop_the_start_naming_both():
    async def body() -> None:
        port = free_udp_base(1)
        url = f"udpin:127.0.0.1:{port}"
        async with _autopilots(port, [1, 2]) as real, _autopilots(port, [1], host="127.0.0.2") as twin:
            with pytest.raises(DuplicateSystemId) as raised:
                await Fleet.connect([url], vehicle_count=2, fleet_origin=ORIGIN, heartbeat_timeout_s=3.0)
            addresses = {f"{h}:{p}" for h, p in (real[0].local_address, twin[0].local_address)}
            assert str(raised.value).startswith(f"system id 1 answers twice on {url}: component 1 from ")
            assert all(address in str(raised.value) for address in addresses), raised.value
        port = free_udp_base(1)
        url = f"udpin:127.0.0.1:{port}"
        async with _autopilots(port, [1, 2]), _autopilots(port, [2], component=2):
            with pytest.raises(DuplicateSystemId, match="system id 2 answers twice .* component [12] .* and component [12]"):
                await Fleet.connect([url], vehicle_count=2, fleet_origin=ORIGIN, heartbeat_timeout_s=3.0)
        # One that speaks only after the assignment is caught before anyone takes off.
        port = free_udp_base(1)
        url = f"udpin:127.0.0.1:{port}"
        async with _autopilots(port, [1, 2]):
            async with await Fleet.connect([url], vehicle_count=2, fleet_origin=ORIGIN,
                                           heartbeat_timeout_s=3.0) as fleet:
                async with _autopilots(port, [1], component=2):
                    await asyncio.sleep(0.1)
                with pytest.raises(DuplicateSystemId, match="system id 1 answers twice"):
                    fleet.check_unique()

    asyncio.run(body())
