"""Follow-me on the real firmware and on its personality, side by side.

One pymavlink session (:class:`tests.interop.follow_session.FollowSession`) flies real PX4 SIH
and a px4 sitl-fleet vehicle through AUTO.FOLLOW_TARGET after a FOLLOW_TARGET stream, and
real ArduCopter SITL and an ardupilot vehicle through Follow (mode 23) after a lead's
GLOBAL_POSITION_INT; the parameter defaults, the ACKs and texts of the mode changes, the
FOLL_OFS_* the vehicle sets itself and the offset it keeps from the target must agree.
"""
from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.modes import PX4_MAIN_MODES
from protocol.param_protocol import ParamEncoding
from protocol.track_report import SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION
from sitl_sim.follow import ARDU_FOLLOW_SPECS, PX4_FOLLOW_SPECS
from tests.integration.conftest import processes, sitl  # noqa: F401  (fixtures)
from tests.interop.follow_session import LEAD_SYSID, FollowSession

pytestmark = pytest.mark.slow

CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
NAN = float("nan")
OFFSET_TOLERANCE_M = 1.5

def both(session: Callable[..., dict], real_args: tuple, ours_args: tuple) -> tuple[dict, dict]:
    """``session`` on the firmware and on its personality at once (blocking pymavlink: a thread each)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        real, ours = pool.submit(session, *real_args), pool.submit(session, *ours_args)
        return real.result(), ours.result()

def px4_follow(url: str, sysid: int) -> dict:
    s = FollowSession(url, sysid=sysid, speedup=1.0, encoding=ParamEncoding.BYTEWISE, lead_source=SOURCE_FOLLOW_TARGET)
    seen: dict = {"params": {spec.name: s.param(spec.name) for spec in PX4_FOLLOW_SPECS}}
    s.arm()
    assert s.command(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN) == M.MAV_RESULT_ACCEPTED
    s.pump(60.0, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 2_200)
    s.pump(3.0)
    s.walk_lead(np.array([15.0, 0.0, 0.0]), np.zeros(3))  # still, on the ground 15 m east of home
    seen["mode_ack"] = s.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, PX4_MAIN_MODES["AUTO"], 8)
    s.pump(25.0)
    seen["still_offset"] = s.vehicle_enu_m() - s.lead_enu_m
    s.walk_lead(s.lead_enu_m, np.array([0.0, 1.5, 0.0]))  # walks north
    s.pump(25.0)
    seen["walking_offset"] = s.vehicle_enu_m() - s.lead_enu_m
    s.silence_lead()
    assert s.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    return seen

def test_px4_follow_target_and_its_personality_agree(px4, sitl) -> None:
    (peer,) = px4(1)
    fleet = sitl("--count", "1", "--autopilot", "px4", count=1)
    real, ours = both(px4_follow, (peer.url, peer.sysid), (f"udpout:127.0.0.1:{fleet.base_port}", 1))
    print({"real": real, "ours": ours})
    assert ours["params"] == pytest.approx(real["params"])
    assert ours["mode_ack"] == real["mode_ack"] == M.MAV_RESULT_ACCEPTED
    for key in ("still_offset", "walking_offset"):
        np.testing.assert_allclose(ours[key], real[key], atol=OFFSET_TOLERANCE_M, err_msg=key)

def ardu_follow(url: str, sysid: int, speedup: float) -> dict:
    s = FollowSession(url, sysid=sysid, speedup=speedup, encoding=ParamEncoding.C_CAST,
                      lead_source=SOURCE_GLOBAL_POSITION)
    follow = (CUSTOM, 23)
    seen: dict = {"FOLL_ENABLE": s.param("FOLL_ENABLE")}
    s.mode(CUSTOM, 4)  # GUIDED, once the EKF has a position
    seen["disabled_ack"] = s.command(M.MAV_CMD_DO_SET_MODE, *follow)
    s.pump(2.0)
    seen["disabled_texts"] = [t for t in s.texts if "FOLL" in t or "FOLLOW" in t]
    s.set_param("FOLL_ENABLE", 1)
    seen["params"] = {spec.name: s.param(spec.name) for spec in ARDU_FOLLOW_SPECS}
    s.arm()
    s.pump(0.5)  # ArduCopter SITL refuses a takeoff in the same instant as the arm
    takeoff = s.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0)
    assert takeoff == M.MAV_RESULT_ACCEPTED, s.texts[-6:]
    s.pump(60.0, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 9_700)
    s.pump(2.0)
    s.walk_lead(np.array([15.0, 0.0, 0.0]), np.zeros(3))
    seen["mode_ack"] = s.command(M.MAV_CMD_DO_SET_MODE, *follow)
    s.pump(10.0 / speedup + 1.0)
    seen["FOLL_SYSID"] = s.param("FOLL_SYSID")
    seen["offsets"] = [s.param(name) for name in ("FOLL_OFS_X", "FOLL_OFS_Y", "FOLL_OFS_Z")]
    s.walk_lead(s.lead_enu_m, np.array([0.0, 1.0, 0.0]))
    s.pump(20.0 / speedup)
    seen["walking_offset"] = s.vehicle_enu_m() - s.lead_enu_m
    assert s.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, 5) == M.MAV_RESULT_ACCEPTED  # LOITER
    s.pump(1.0)
    seen["offsets_after"] = [s.param(name) for name in ("FOLL_OFS_X", "FOLL_OFS_Y", "FOLL_OFS_Z")]
    s.silence_lead()
    assert s.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    return seen

def test_arducopter_follow_and_its_personality_agree(arducopter, sitl) -> None:
    speedup = 5.0
    (peer,) = arducopter(1, speedup=speedup)
    fleet = sitl("--count", "1", "--autopilot", "ardupilot", "--speedup", f"{speedup:g}", count=1)
    real, ours = both(ardu_follow, (peer.url, peer.sysid, speedup), (f"udpout:127.0.0.1:{fleet.base_port}", 1, speedup))
    print({"real": real, "ours": ours})
    assert ours["FOLL_ENABLE"] == real["FOLL_ENABLE"] == 0
    assert ours["disabled_ack"] == real["disabled_ack"]
    assert ours["disabled_texts"] == real["disabled_texts"]
    assert ours["params"] == pytest.approx(real["params"])
    assert ours["mode_ack"] == real["mode_ack"] == M.MAV_RESULT_ACCEPTED
    assert ours["FOLL_SYSID"] == real["FOLL_SYSID"] == LEAD_SYSID
    np.testing.assert_allclose(ours["offsets"], real["offsets"], atol=OFFSET_TOLERANCE_M)
    np.testing.assert_allclose(ours["walking_offset"], real["walking_offset"], atol=OFFSET_TOLERANCE_M)
    assert ours["offsets_after"] == real["offsets_after"]
