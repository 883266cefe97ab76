"""sitl-fleet --shared-port: every vehicle behind one UDP port, routed by target, frames packed;
fleets past one network's system ids as several networks."""
from __future__ import annotations

import asyncio
import socket

import numpy as np

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.link import MAX_DATAGRAM_BYTES
from sitl_sim.fleet import FleetConfig
from sitl_sim.shared_port import BROADCAST_REPEAT_S, SharedPort
from tests.fleet_process import GCS_HEARTBEAT, GcsClient, free_udp_base, sitl_fleet


def _gcs_heartbeat() -> M.MAVLink_message:
    msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    msg._header = M.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
    return msg


def _addressed(target: int) -> M.MAVLink_message:
    msg = M.MAVLink_param_request_read_message(target, 1, b"MAV_SYS_ID", -1)
    msg._header = M.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
    return msg


def test_a_port_routes_by_target_and_hands_each_vehicle_a_senders_heartbeat_at_most_four_times_a_second():
    delivered: list[tuple[int, str]] = []
    now_s = [0.0]
    port = SharedPort([1, 2, 3], deliver=lambda i, msg: delivered.append((i, msg.get_type())), clock=lambda: now_s[0])
    port.on_message(_addressed(2))
    port.on_message(_addressed(9))  # nobody here
    assert delivered == [(1, "PARAM_REQUEST_READ")]
    delivered.clear()
    for _ in range(5):  # a ground station's HEARTBEAT for each of its vehicles, within one tick
        port.on_message(_gcs_heartbeat())
    assert delivered == [(0, "HEARTBEAT"), (1, "HEARTBEAT"), (2, "HEARTBEAT")]
    now_s[0] = BROADCAST_REPEAT_S
    port.on_message(_gcs_heartbeat())
    assert len(delivered) == 6


def test_a_thousand_vehicles_are_four_networks_of_250():
    config = FleetConfig(initial_positions_m=np.zeros((1000, 3)), origin=GeoPoint(53.5, 10.1, 10.0),
                         autopilots=("px4",) * 1000, shared_port=20000)
    assert (config.network_count, config.network_size) == (4, 250)
    assert [config.network_of(i) for i in (0, 249, 250, 999)] == [0, 0, 1, 3]
    assert [config.system_id_of(i) for i in (0, 249, 250, 999)] == [1, 250, 1, 250]
    small = FleetConfig(initial_positions_m=np.zeros((254, 3)), origin=GeoPoint(53.5, 10.1, 10.0),
                        autopilots=("px4",) * 254)
    assert (small.network_count, small.system_id_of(253)) == (1, 254)


def test_every_vehicle_answers_on_the_one_port_and_a_tick_leaves_packed():
    async def body(port: int) -> tuple[dict[int, int], int, int]:
        client = await GcsClient.connect(port, sysid=2)
        values = {}
        for sysid in (3, 1, 2):
            with client.link.subscribe(lambda m: m.get_type() == "PARAM_VALUE") as replies:
                client.link.send(M.MAVLink_param_request_read_message(sysid, 1, b"MAV_SYS_ID", -1))
                reply = await replies.get(timeout_s=2.0)
                values[sysid] = reply.get_srcSystem()
        await asyncio.sleep(0.3)
        assert len(client.by_type["PARAM_VALUE"]) == 3  # nobody answered a request addressed to another
        await client.close()
        # A raw socket counts datagrams against the frames in them.
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.settimeout(1.0)
        raw.sendto(GCS_HEARTBEAT.pack(M.MAVLink(None, srcSystem=255, srcComponent=190)), ("127.0.0.1", port))
        datagrams = frames = 0
        loop = asyncio.get_running_loop()
        end = loop.time() + 1.0
        while loop.time() < end:
            data = await loop.run_in_executor(None, raw.recv, 65536)
            assert len(data) <= MAX_DATAGRAM_BYTES
            parser = M.MAVLink(None)
            datagrams += 1
            frames += len(parser.parse_buffer(data) or [])
        raw.close()
        return values, datagrams, frames

    port = free_udp_base(1)
    with sitl_fleet("--count", "3", "--shared-port", str(port), "--stream", "LOCAL_POSITION_NED=20",
                    "--stream", "HEARTBEAT=1", count=3):
        values, datagrams, frames = asyncio.run(body(port))
    assert values == {1: 1, 2: 2, 3: 3}  # each answered the request addressed to it
    assert frames >= 2 * datagrams  # three vehicles' reports of a tick share a datagram
