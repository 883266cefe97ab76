"""Missions, fences and rally points uploaded to and downloaded from a sitl-fleet vehicle of each
personality by the clients a user has: MAVSDK (``mission``, ``mission_raw``, ``geofence``) and
pymavlink's waypoint file loader as MAVProxy's ``wp load`` / ``wp list`` / ``fence`` use it.

The vehicle answers as the firmware does (sitl_sim.mission_server); these check that the
standard clients get through an upload, a download and a clear without a timeout.
"""
from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon
from mavsdk.plugins.mission import MissionItem, MissionPlan
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from pymavlink import mavutil, mavwp

from protocol.dialect import mavlink as M
from tests.interop.mavsdk_client import STEP_TIMEOUT_S, mavsdk_autopilot

pytestmark = pytest.mark.slow

HOME_LAT_DEG, HOME_LON_DEG = 47.397742, 8.545594  # sitl-fleet's default origin
NAN = float("nan")


def raw_waypoints(count: int, mission_type: int = M.MAV_MISSION_TYPE_MISSION,
                  command: int = M.MAV_CMD_NAV_WAYPOINT) -> list[RawItem]:
    return [RawItem(seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, int(seq == 0), 1, 0.0, 2.0, 0.0, NAN,
                    round((HOME_LAT_DEG + 1e-4 * seq) * 1e7), round(HOME_LON_DEG * 1e7), 10.0 + seq, mission_type)
            for seq in range(count)]


async def mavsdk_session(port: int, family: str) -> dict[str, object]:
    seen: dict[str, object] = {}
    async with mavsdk_autopilot(port) as system:
        raw, fence = MissionRawAsync(system), GeofenceAsync(system)
        async with asyncio.timeout(STEP_TIMEOUT_S):
            sent = raw_waypoints(4)
            await raw.upload_mission(sent)
            got = await raw.download_mission()
            seen["mission"] = [(i.seq, i.command, i.x, i.y, i.z) for i in got]
            seen["sent"] = [(i.seq, i.command, i.x, i.y, i.z) for i in sent]
            square = [Point(HOME_LAT_DEG + dlat, HOME_LON_DEG + dlon)
                      for dlat, dlon in ((-1e-3, -1e-3), (-1e-3, 1e-3), (1e-3, 1e-3), (1e-3, -1e-3))]
            await fence.upload_geofence(GeofenceData([Polygon(square, FenceType.INCLUSION)],
                                                     [Circle(Point(HOME_LAT_DEG, HOME_LON_DEG), 300.0,
                                                             FenceType.INCLUSION)]))
            seen["fence"] = [(i.command, i.param1) for i in await raw.download_geofence()]
            await raw.upload_rally_points(raw_waypoints(2, M.MAV_MISSION_TYPE_RALLY, M.MAV_CMD_NAV_RALLY_POINT))
            seen["rally"] = len(await raw.download_rallypoints())
            if family == "px4":  # the plan MAVSDK's own mission example uploads
                plan = MissionPlan([MissionItem(HOME_LAT_DEG + 1e-4 * k, HOME_LON_DEG, 10.0, 5.0, True, NAN, NAN,
                                                MissionItem.CameraAction.NONE, NAN, NAN, 1.0, NAN, NAN,
                                                MissionItem.VehicleAction.NONE) for k in range(3)])
                await MissionAsync(system).upload_mission(plan)
                seen["plan"] = len((await MissionAsync(system).download_mission()).mission_items)
            await raw.clear_mission()
            seen["cleared"] = len(await raw.download_mission())
    return seen


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_mavsdk_uploads_and_downloads_a_mission_a_geofence_and_rally_points(sitl, family):
    fleet = sitl("--count", "1", "--autopilot", family, count=1)
    seen = asyncio.run(mavsdk_session(fleet.base_port, family))
    first = 1 if family == "ardupilot" else 0  # ArduPilot's item 0 is home, whatever was sent
    assert seen["mission"][first:] == seen["sent"][first:]
    vertex = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    assert seen["fence"] == [(vertex, 4.0)] * 4 + [(M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 300.0)]
    assert seen["rally"] == 2
    if family == "px4":
        assert seen["plan"] == 3
    assert seen["cleared"] <= first  # no waypoint left (MAVSDK's clear leaves ArduPilot's home item 0)
    assert fleet.process.poll() is None


WAYPOINT_FILE = f"""QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t{HOME_LAT_DEG}\t{HOME_LON_DEG}\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t{HOME_LAT_DEG}\t{HOME_LON_DEG}\t10.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t{HOME_LAT_DEG + 3e-4}\t{HOME_LON_DEG}\t10.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t{HOME_LAT_DEG + 3e-4}\t{HOME_LON_DEG + 3e-4}\t10.0\t1
4\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


class WaypointClient:
    """What MAVProxy's wp and fence modules send, driven with pymavlink's :class:`mavwp.MAVWPLoader`."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self.conn.wait_heartbeat(timeout=STEP_TIMEOUT_S)
        self.target = (self.conn.target_system, self.conn.target_component)

    def recv(self, kinds: tuple[str, ...]) -> M.MAVLink_message:
        deadline = time.monotonic() + STEP_TIMEOUT_S
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(type=list(kinds), blocking=True, timeout=0.5)
            if msg is not None:
                return msg
        raise AssertionError(f"no {kinds} within {STEP_TIMEOUT_S} s")

    def load(self, loader: mavwp.MAVWPLoader, mission_type: int) -> int:
        """``wp load``: MISSION_COUNT, then each requested item; the MISSION_ACK's result."""
        self.conn.mav.mission_count_send(*self.target, loader.count(), mission_type)
        while True:
            msg = self.recv(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"))
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            item = loader.wp(msg.seq)
            item.target_system, item.target_component, item.mission_type = *self.target, mission_type
            self.conn.mav.send(item)

    def list(self, mission_type: int) -> list[M.MAVLink_message]:
        """``wp list``: MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for each item, then the ACK."""
        self.conn.mav.mission_request_list_send(*self.target, mission_type)
        count = self.recv(("MISSION_COUNT",)).count
        items = []
        for seq in range(count):
            self.conn.mav.mission_request_int_send(*self.target, seq, mission_type)
            items.append(self.recv(("MISSION_ITEM_INT",)))
        self.conn.mav.mission_ack_send(*self.target, M.MAV_MISSION_ACCEPTED, mission_type)
        return items

    def clear(self, mission_type: int) -> int:
        self.conn.mav.mission_clear_all_send(*self.target, mission_type)
        return self.recv(("MISSION_ACK",)).type


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_mavproxy_style_wp_load_list_and_clear_of_missions_fences_and_rally_points(sitl, family, tmp_path: Path):
    fleet = sitl("--count", "1", "--autopilot", family, count=1)
    client = WaypointClient(fleet.base_port)
    path = tmp_path / "mission.waypoints"
    path.write_text(WAYPOINT_FILE)
    mission = mavwp.MAVWPLoader(target_system=client.target[0], target_component=client.target[1])
    mission.load(str(path))
    fence = mavwp.MAVWPLoader()
    for k in range(3):  # a triangle, as MAVProxy's fence module sends polygon vertices
        fence.add(M.MAVLink_mission_item_int_message(
            0, 0, k, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 0, 1, 3, 0, 0, 0,
            round((HOME_LAT_DEG + (1e-3 if k == 1 else -1e-3)) * 1e7),
            round((HOME_LON_DEG + (1e-3 if k == 2 else -1e-3)) * 1e7), 0, M.MAV_MISSION_TYPE_FENCE))
    rally = mavwp.MAVWPLoader()
    rally.add(M.MAVLink_mission_item_int_message(0, 0, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                 M.MAV_CMD_NAV_RALLY_POINT, 0, 1, 0, 0, 0, 0,
                                                 round(HOME_LAT_DEG * 1e7), round(HOME_LON_DEG * 1e7), 15, 2))
    for loader, mission_type in ((mission, M.MAV_MISSION_TYPE_MISSION), (fence, M.MAV_MISSION_TYPE_FENCE),
                                 (rally, M.MAV_MISSION_TYPE_RALLY)):
        assert client.load(loader, mission_type) == M.MAV_MISSION_ACCEPTED
        listed = client.list(mission_type)
        assert [i.command for i in listed] == [loader.wp(k).command for k in range(loader.count())]
        first = 1 if mission_type == M.MAV_MISSION_TYPE_MISSION else 0  # item 0: home on ArduPilot
        for got, k in zip(listed[first:], range(first, loader.count())):
            sent = loader.wp(k)
            # The file's items ride in the legacy MISSION_ITEM: float32 degrees, about 4e-6 deg apart here.
            lat_e7, tolerance = (sent.x, 0) if isinstance(sent.x, int) else (round(sent.x * 1e7), 50)
            assert abs(got.x - lat_e7) <= tolerance and got.z == pytest.approx(sent.z)
        assert client.clear(mission_type) == M.MAV_MISSION_ACCEPTED
        after = client.list(mission_type)
        assert len(after) == 0
    assert fleet.process.poll() is None
