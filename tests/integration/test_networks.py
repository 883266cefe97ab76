"""Past 254: one ``sitl-fleet`` of 300 vehicles serves two networks of 150 on two ports, and one
ground station takes them as (network, system id), every command reaching its own vehicle."""
from __future__ import annotations

import asyncio

from gcs.flight.fleet import Fleet
from protocol.commands import send_command
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from tests.fleet_process import free_udp_base

COUNT = 300
ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)  # sitl-fleet's default home


def test_three_hundred_vehicles_are_two_networks_of_their_own_system_ids(sitl):
    port = free_udp_base(2)
    # Position reports only: 300 idle vehicles' default streams would keep a loaded machine's cores busy.
    sitl("--count", str(COUNT), "--shared-port", str(port), "--stream", "HEARTBEAT=1",
         "--stream", "LOCAL_POSITION_NED=2", count=1)

    async def body() -> None:
        urls = [f"udpout:127.0.0.1:{port}", f"udpout:127.0.0.1:{port + 1}"]
        async with await Fleet.connect(urls, networks=["east", "west"], vehicle_count=COUNT, fleet_origin=ORIGIN,
                                       heartbeat_timeout_s=30.0) as fleet:
            assert [(v.network, v.system_id) for v in fleet] == (
                [("east", i) for i in range(1, 151)] + [("west", i) for i in range(1, 151)])
            assert fleet.other_systems() == []
            # System 7 is two vehicles: each network's command reaches its own, and only it answers.
            east, west = fleet[fleet.index_of(7, "east")], fleet[fleet.index_of(7, "west")]
            assert east.link is not fleet.routers[1].link and west.link is fleet.routers[1].link
            for vehicle in (east, west):
                result = await send_command(vehicle.link, target_system=7, target_component=1,
                                            command=M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                            params=(M.MAVLINK_MSG_ID_ATTITUDE, 100_000), timeout_s=2.0, retries=3)
                assert result.accepted
            await asyncio.sleep(1.0)
            # Both vehicles 7 now stream ATTITUDE, each to its own vehicle of the ground station; nobody else does.
            assert east.tilt_rad is not None and west.tilt_rad is not None
            assert sum(v.tilt_rad is not None for v in fleet) == 2

    asyncio.run(body())
