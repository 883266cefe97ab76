"""How the real firmware forwards the ADS-B traffic its receiver hears, and the personality beside it.

One sequence is played to real ArduCopter SITL (ADSB_TYPE 1: a uAvionix receiver speaking MAVLink)
or PX4 SIH and to a sitl-fleet vehicle of the same family: ADSB_VEHICLE reports of one aircraft at
2 Hz, as a receiver on the autopilot's port sends them, first without asking for the ADSB_VEHICLE
stream, then after asking for it at 10 Hz, then none. What each forwards must agree: whether it
forwards unasked, how often, and how long it goes on after the aircraft falls silent.
"""
from __future__ import annotations

import asyncio
import statistics
import time
from pathlib import Path

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.link import open_link
from protocol.track_report import SOURCE_ADSB, TrackReport, adsb_vehicle_message
from tests.integration.conftest import processes, sitl  # noqa: F401  (fixtures)

GCS = (255, M.MAV_COMP_ID_MISSIONPLANNER)
HOME = GeoPoint(lat_deg=53.567, lon_deg=10.106, alt_m=10.0)  # benchmarks.peers.DEFAULT_HOME's place
REPORT_INTERVAL_S = 0.5
UNASKED_REPORTS = 4
ASKED_REPORTS = 10
AFTER_S = 7.0
ADSB_RECEIVER_PARM = "ADSB_TYPE 1\n"  # ArduCopter ships its ADS-B driver off
ARDUCOPTER_LOCATION_S = 22.0  # AP_ADSB takes reports once the vehicle knows where it is (EKF origin at 20 s)


async def forwarding(url: str, sysid: int, *, settle_s: float) -> dict[str, object]:
    """Play the sequence to the autopilot at ``url``; what it forwarded (wall times, s, at speed-up 1)."""
    heard: list[tuple[float, M.MAVLink_message]] = []
    link = await open_link(url, source_system=GCS[0], source_component=GCS[1],
                           on_message=lambda m: heard.append((time.monotonic(), m))
                           if m.get_type() in ("ADSB_VEHICLE", "COMMAND_ACK") and m.get_srcSystem() == sysid else None)
    receiver = M.MAVLink(None, srcSystem=sysid, srcComponent=M.MAV_COMP_ID_ADSB)
    heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)

    async def report(k: int) -> None:
        aircraft = TrackReport.from_enu(source=SOURCE_ADSB, ident=0xABCDEF, pos_enu_m=np.array([100.0 + 3.5 * k, 0, 30]),
                                        vel_enu_mps=np.array([7.0, 0.0, 0.0]), origin=HOME, callsign="TEST")
        link.send_bytes(adsb_vehicle_message(receiver, aircraft).pack(receiver))
        receiver.seq = (receiver.seq + 1) & 0xFF
        if k % 2 == 0:
            link.send(heartbeat)
        await asyncio.sleep(REPORT_INTERVAL_S)

    try:
        link.send(heartbeat)
        await asyncio.sleep(settle_s)
        for k in range(UNASKED_REPORTS):
            await report(k)
        unasked = sum(m.get_type() == "ADSB_VEHICLE" for _, m in heard)
        link.send(M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                 M.MAVLINK_MSG_ID_ADSB_VEHICLE, 100_000, 0, 0, 0, 0, 0))
        for k in range(UNASKED_REPORTS, UNASKED_REPORTS + ASKED_REPORTS):
            await report(k)
        last_report = time.monotonic() - REPORT_INTERVAL_S
        await asyncio.sleep(AFTER_S)
    finally:
        await link.aclose()
    acks = [m.result for _, m in heard if m.get_type() == "COMMAND_ACK"]
    times = [t for t, m in heard if m.get_type() == "ADSB_VEHICLE"][unasked:]
    return {"unasked": unasked, "ack": acks[:1], "forwarded": len(times),
            "interval_s": statistics.median(np.diff(times)) if len(times) > 2 else None,
            "after_last_report_s": times[-1] - last_report if times else None,
            "flags": {m.flags for _, m in heard if m.get_type() == "ADSB_VEHICLE"}}


@pytest.mark.async_timeout_s(150.0)
async def test_arducopter_streams_its_list_once_asked_as_the_personality_does(arducopter, sitl, tmp_path):  # noqa: F811
    parm = Path(tmp_path) / "adsb.parm"
    parm.write_text(ADSB_RECEIVER_PARM)
    (peer,) = arducopter(1, defaults=[parm])
    fleet = sitl("--autopilot", "ardupilot", "--home", "53.567,10.106,10", count=1)
    real, ours = await asyncio.gather(forwarding(peer.url, 1, settle_s=ARDUCOPTER_LOCATION_S),
                                      forwarding(f"udpout:127.0.0.1:{fleet.base_port}", 1, settle_s=1.0))
    print(f"ArduCopter: {real}\npersonality: {ours}")
    for side in (real, ours):
        assert side["unasked"] == 0 and side["ack"] == [M.MAV_RESULT_ACCEPTED], side
        assert side["interval_s"] == pytest.approx(1.0, abs=0.15), side  # a pass a second, though heard at 2 Hz
        assert 3.5 < side["after_last_report_s"] < 5.6, side  # the aircraft stays in the list 5 s
    assert abs(real["forwarded"] - ours["forwarded"]) <= 2
    assert real["flags"] == ours["flags"]  # passed on as received


@pytest.mark.async_timeout_s(120.0)
async def test_px4_forwards_each_report_unasked_as_the_personality_does(px4, sitl):  # noqa: F811
    (peer,) = px4(1)
    fleet = sitl("--autopilot", "px4", "--home", "53.567,10.106,10", count=1)
    real, ours = await asyncio.gather(forwarding(peer.url, peer.sysid, settle_s=2.0),
                                      forwarding(f"udpout:127.0.0.1:{fleet.base_port}", 1, settle_s=1.0))
    print(f"PX4: {real}\npersonality: {ours}")
    for side in (real, ours):
        assert side["unasked"] == UNASKED_REPORTS and side["ack"] == [M.MAV_RESULT_ACCEPTED], side
        assert side["forwarded"] == ASKED_REPORTS, side
        assert side["after_last_report_s"] < 0.3, side  # nothing after the last report
    assert real["flags"] == ours["flags"]  # the six it maps
