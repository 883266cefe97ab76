"""The boot of a personality: the firmware's order of GPS fix, EKF origin, pre-arm bit and arming.

In process against :mod:`sitl_sim.boot`'s timelines, and over real UDP against a ``sitl-fleet``
ArduCopter booting at the firmware's measured times (sped up 10x).
"""
from __future__ import annotations

import asyncio

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from sitl_sim.autopilot import ACCEPTED, VehicleView, make_autopilot
from sitl_sim.boot import TIMELINES
from tests.fleet_process import GcsClient, sitl_fleet

DT_S = 0.025


def _boot_texts_and_first_arm(family: str, boot: str, until_s: float, mode: str | None = None
                              ) -> tuple[list[tuple[float, str]], float]:
    """The STATUSTEXTs of a vehicle on the ground (in ``mode``) trying to arm every tick, and when it first could."""
    ap = make_autopilot(family, system_id=1, home_enu_m=np.zeros(3), boot=boot)
    if mode is not None:
        ap.set_mode(mode)
        ap.events.clear()
    texts, armed_at, t = [], None, 0.0
    view = VehicleView(pos_m=np.zeros(3), vel_mps=np.zeros(3), yaw_rad=0.0, on_ground=True)
    while t < until_s:
        ap.update(t, view)
        if armed_at is None and ap.arm(True, force=False) == ACCEPTED:
            armed_at = t
        texts += [(t, text) for _, text in ap.events]
        ap.events.clear()
        t = round(t + DT_S, 9)
    return texts, armed_at


@pytest.mark.parametrize("boot", ["short", "firmware"])
def test_arducopter_says_its_boot_in_the_firmware_order_and_arms_only_with_a_position_estimate(boot):
    timeline = TIMELINES["ardupilot"][boot]
    texts, armed_at = _boot_texts_and_first_arm("ardupilot", boot, timeline.armable_s + 1.0, mode="GUIDED")
    assert armed_at == pytest.approx(timeline.armable_s, abs=DT_S)
    said = list(dict.fromkeys(text for _, text in texts))
    assert said[0] == "Arm: Need Position Estimate"
    assert [text for text in said if text.startswith(("GPS", "EKF"))] == [
        "GPS 1: detected u-blox", "EKF3 IMU0 origin set", "EKF3 IMU0 is using GPS"]
    prearm_at = [t for t, text in texts if text == "PreArm: Need Position Estimate"]
    assert prearm_at and max(prearm_at) < timeline.armable_s
    assert "Armed" in said and said.index("Armed") > said.index("EKF3 IMU0 is using GPS")


def test_arducopter_arms_in_a_mode_without_position_once_its_prearm_bit_is_set():
    # The pre-arm checks (and SYS_STATUS's bit) are the current mode's: STABILIZE needs no position estimate.
    timeline = TIMELINES["ardupilot"]["firmware"]
    _, armed_at = _boot_texts_and_first_arm("ardupilot", "firmware", timeline.armable_s, mode="STABILIZE")
    assert armed_at == pytest.approx(timeline.prearm_bit_s, abs=DT_S) and armed_at < timeline.armable_s


def test_px4_arms_after_its_heading_estimate():
    timeline = TIMELINES["px4"]["firmware"]
    texts, armed_at = _boot_texts_and_first_arm("px4", "firmware", 6.0)
    assert armed_at == pytest.approx(timeline.armable_s, abs=DT_S)
    assert "Preflight Fail: heading estimate not stable" in [text for _, text in texts]


def test_an_instant_boot_arms_at_once():
    _, armed_at = _boot_texts_and_first_arm("ardupilot", "instant", 0.1)
    assert armed_at == 0.0


SPEEDUP = 10


def test_an_arducopter_sends_no_local_position_before_its_ekf_origin_and_its_fix_comes_first():
    async def body(base: int) -> None:
        client = await GcsClient.connect(base, sysid=1)
        try:
            for msg_id in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                           M.MAVLINK_MSG_ID_SYS_STATUS):
                assert (await client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000)).result \
                    == M.MAV_RESULT_ACCEPTED
            assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_FAILED
            # Asked for its origin before it has one: ACCEPTED, and nothing comes (ArduPilot's try_send_message).
            assert (await client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)).result \
                == M.MAV_RESULT_ACCEPTED
            await client.wait("STATUSTEXT", lambda m: m.text == "EKF3 IMU0 is using GPS", timeout_s=60 / SPEEDUP + 5)
            assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
            assert (await client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)).result \
                == M.MAV_RESULT_ACCEPTED
            await client.wait("GPS_GLOBAL_ORIGIN")
        finally:
            await client.close()
        timeline = TIMELINES["ardupilot"]["firmware"]
        log = client.log
        origin_set = next(i for i, m in enumerate(log) if m.get_type() == "STATUSTEXT" and m.text ==
                          "EKF3 IMU0 origin set")
        assert not [m for m in log[:origin_set] if m.get_type() in ("LOCAL_POSITION_NED", "GPS_GLOBAL_ORIGIN")]
        first_local = client.by_type["LOCAL_POSITION_NED"][0]
        assert first_local.time_boot_ms / 1000 >= timeline.ekf_origin_s - 1e-3
        fixes = [m.fix_type for m in client.by_type["GPS_RAW_INT"]]
        assert fixes[0] == M.GPS_FIX_TYPE_NO_GPS and fixes[-1] == M.GPS_FIX_TYPE_3D_FIX and fixes == sorted(fixes)
        first_fix = next(m for m in client.by_type["GPS_RAW_INT"] if m.fix_type == M.GPS_FIX_TYPE_3D_FIX)
        assert first_fix.time_usec / 1e6 == pytest.approx(timeline.gps_fix_s, abs=0.15)
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        healthy = [bool(m.onboard_control_sensors_health & bit) for m in client.by_type["SYS_STATUS"]]
        assert all(m.onboard_control_sensors_present & bit for m in client.by_type["SYS_STATUS"])
        assert healthy[0] is False and healthy[-1] is True and healthy == sorted(healthy)

    with sitl_fleet("--count", "1", "--autopilot", "ardupilot", "--boot", "firmware", "--speedup", str(SPEEDUP),
                    count=1) as (_proc, base):
        asyncio.run(body(base))
