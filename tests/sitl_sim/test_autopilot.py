"""The autopilot state machines without physics or sockets: GCS failsafe, setpoint fence, offboard loss.

A kinematic stand-in for the vehicle follows each reference (position where it is tracked,
velocity where it is not, at most 5 m/s) on a 50 Hz sim clock, so the timings below are
the autopilot's own, in sim time.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import ardupilot, px4
from protocol.dialect import mavlink as M
from sitl_sim.autopilot import (ACCEPTED, DENIED, FAILSAFE_LAND_PAUSE_S, Autopilot, LandedState, Target, VehicleView,
                                make_autopilot)

DT_S = 0.02
HOME_M = np.array([100.0, -50.0, 0.0])
GCS = 255
Z_M = 10.0


class Flight:
    """One autopilot and a point-mass vehicle that goes where the reference says (ENU, m)."""

    def __init__(self, family: str) -> None:
        self.ap: Autopilot = make_autopilot(family, system_id=1, home_enu_m=HOME_M)
        self.pos = HOME_M.copy()
        self.vel = np.zeros(3)
        self.t = 0.0
        self.texts: list[str] = []
        self.step()

    def step(self) -> None:
        view = VehicleView(pos_m=self.pos.copy(), vel_mps=self.vel.copy(), yaw_rad=0.0,
                           on_ground=bool(self.pos[2] <= 0.0))
        ref, motors = self.ap.update(self.t, view)
        if motors:
            goal = np.where(ref.track_pos, ref.pos_m, self.pos + ref.vel_mps * DT_S)
        else:
            goal = self.pos + np.array([0.0, 0.0, -5.0 * DT_S])
        move = goal - self.pos
        norm = float(np.linalg.norm(move))
        if norm > 5.0 * DT_S:
            move *= 5.0 * DT_S / norm
        new = self.pos + move
        new[2] = max(new[2], 0.0)
        self.vel = (new - self.pos) / DT_S
        self.pos = new
        self.texts += [text for _, text in self.ap.events]
        self.ap.events.clear()
        self.t = round(self.t + DT_S, 9)

    def run(self, seconds: float, *, heartbeat_every_s: float | None = None, target: Target | None = None,
            until=None) -> None:
        """Fly ``seconds`` of sim time, with GCS heartbeats and a 20 Hz target stream if given."""
        end = self.t + seconds
        next_beat = self.t
        while self.t < end - 1e-9:
            if heartbeat_every_s is not None and self.t >= next_beat - 1e-9:
                self.ap.heard_heartbeat(GCS)
                next_beat += heartbeat_every_s
            if target is not None and round(self.t / DT_S) % 2 == 0:
                self.ap.offer_target(target)
            self.step()
            if until is not None and until(self):
                return

    def in_guided_at(self, target_m: np.ndarray) -> None:
        """ArduCopter: GUIDED, armed, took off, holding a position target, the GCS heard."""
        ap = self.ap
        assert ap.set_mode("GUIDED") == ACCEPTED
        assert ap.arm(True, force=False) == ACCEPTED
        assert ap.takeoff(Z_M, 0.0) == ACCEPTED
        self.run(20.0, heartbeat_every_s=1.0, until=lambda f: f.ap.landed_state == LandedState.IN_AIR)
        self.run(10.0, heartbeat_every_s=1.0, target=Target(pos_m=target_m))
        assert np.linalg.norm(self.pos - target_m) < 0.1


def _airborne(family: str) -> Flight:
    """A vehicle hovering at Z_M above home under external control (GUIDED or OFFBOARD)."""
    flight = Flight(family)
    if family == "ardupilot":
        flight.in_guided_at(_above_home())
        return flight
    target = Target(pos_m=_above_home())
    assert flight.ap.arm(True, force=False) == ACCEPTED
    flight.run(1.0, target=target)
    assert flight.ap.set_mode("OFFBOARD") == ACCEPTED
    flight.run(10.0, target=target)
    assert flight.ap.landed_state == LandedState.IN_AIR
    return flight


def _above_home(east: float = 0.0, north: float = 0.0, up: float = Z_M) -> np.ndarray:
    return HOME_M + np.array([east, north, up])


# The fence parameters that switch each family's fence on at 2000 m and 100 m (both ship it off).
FENCE_ON = {"ardupilot": {"FENCE_ENABLE": 1, "FENCE_RADIUS": 2000.0, "FENCE_ALT_MAX": 100.0},
            "px4": {"GF_MAX_HOR_DIST": 2000.0, "GF_MAX_VER_DIST": 100.0}}


def _fence_on(ap: Autopilot) -> None:
    for name, value in FENCE_ON[ap.family].items():
        ap.params.set(name, value)


def test_gcs_loss_holds_the_target_for_the_timeout_then_lands_pauses_and_disarms():
    flight = Flight("ardupilot")
    target = _above_home(5.0, 5.0)
    flight.in_guided_at(target)
    lost_s = flight.t
    flight.ap.heard_heartbeat(GCS)
    timeout = flight.ap.params["FS_GCS_TIMEOUT"]
    flight.run(timeout - 0.1)
    assert flight.ap.mode == "GUIDED" and not flight.ap.gcs_failsafe
    flight.run(0.2)
    assert flight.ap.mode == "LAND" and flight.ap.gcs_failsafe
    assert "GCS Failsafe" in flight.texts
    # set_mode_land_with_pause: it holds where it was for 4 s, then descends.
    flight.run(FAILSAFE_LAND_PAUSE_S - 0.2)
    assert np.linalg.norm(flight.pos - target) < 0.05
    flight.run(1.0)
    assert flight.pos[2] < Z_M - 0.2 and np.linalg.norm(flight.pos[:2] - target[:2]) < 0.05
    flight.run(60.0, until=lambda f: not f.ap.armed)
    assert not flight.ap.armed and flight.pos[2] == 0.0 and flight.ap.mode == "LAND"
    land_s = Z_M / (flight.ap.params["LAND_SPEED"] / 100.0)
    expected_s = timeout + FAILSAFE_LAND_PAUSE_S + land_s + flight.ap.params["DISARM_DELAY"]
    assert flight.t - lost_s == pytest.approx(expected_s, abs=0.5)


def test_no_failsafe_while_the_gcs_heartbeat_arrives():
    flight = Flight("ardupilot")
    flight.in_guided_at(_above_home())
    flight.run(60.0, heartbeat_every_s=1.0)
    assert flight.ap.mode == "GUIDED" and flight.ap.armed and not flight.ap.gcs_failsafe
    assert not any("GCS Failsafe" in text for text in flight.texts)


@pytest.mark.parametrize("why", ["FS_GCS_ENABLE=0", "another system", "never heard"])
def test_no_failsafe_when_disabled_or_our_gcs_never_spoke(why):
    flight = Flight("ardupilot")
    if why == "FS_GCS_ENABLE=0":
        flight.ap.params.set("FS_GCS_ENABLE", 0)
    flight.ap.set_mode("GUIDED")
    flight.ap.arm(True, force=False)
    flight.ap.takeoff(Z_M, 0.0)
    beat = None if why == "never heard" else 1.0
    if why == "another system":
        flight.ap.params.set("MAV_GCS_SYSID", 254)
    flight.run(20.0, heartbeat_every_s=beat)
    flight.run(60.0)
    assert flight.ap.mode == "GUIDED" and flight.ap.armed and not flight.ap.gcs_failsafe


def test_gcs_back_before_the_timeout_changes_nothing_after_it_clears_but_stays_in_land():
    flight = Flight("ardupilot")
    flight.in_guided_at(_above_home())
    flight.run(4.0)  # silent, but less than FS_GCS_TIMEOUT
    flight.run(10.0, heartbeat_every_s=1.0)
    assert flight.ap.mode == "GUIDED" and not any("GCS Failsafe" in text for text in flight.texts)
    flight.run(6.0)
    assert flight.ap.mode == "LAND"
    flight.run(3.0, heartbeat_every_s=1.0)
    assert "GCS Failsafe Cleared" in flight.texts and not flight.ap.gcs_failsafe
    assert flight.ap.mode == "LAND"


def test_gcs_loss_on_the_ground_disarms_and_the_action_follows_fs_gcs_enable():
    flight = Flight("ardupilot")
    flight.ap.set_mode("GUIDED")
    flight.ap.arm(True, force=False)
    flight.run(1.0, heartbeat_every_s=1.0)
    flight.run(6.0)
    assert not flight.ap.armed and "GCS Failsafe - Disarming" in flight.texts
    rtl = Flight("ardupilot")
    rtl.ap.params.set("FS_GCS_ENABLE", 1)
    rtl.in_guided_at(_above_home(30.0))
    rtl.run(6.0)
    assert rtl.ap.mode == "RTL"


def test_guided_target_velocity_stops_after_guid_timeout_and_its_position_is_held():
    flight = Flight("ardupilot")
    flight.in_guided_at(_above_home())
    # Far enough that the vehicle is still on its way when the target times out.
    moving = Target(pos_m=_above_home(200.0), vel_mps=np.array([1.0, 0.0, 0.0]))
    flight.run(1.0, heartbeat_every_s=1.0, target=moving)
    assert flight.ap.target is not None and flight.ap.target.vel_mps is not None
    flight.run(flight.ap.params["GUID_TIMEOUT"] + 0.2, heartbeat_every_s=1.0)
    held = flight.ap.target
    assert held is not None and held.vel_mps is None and held.acc_mps2 is None
    np.testing.assert_array_equal(held.pos_m, moving.pos_m)
    assert "Guided target timed out: stopping" in flight.texts


def test_px4_offboard_loss_holds_then_lands_and_disarms_on_its_timeouts():
    flight = Flight("px4")
    ap = flight.ap
    target = Target(pos_m=_above_home(3.0))
    assert ap.arm(True, force=False) == ACCEPTED
    flight.run(1.0, target=target)
    assert ap.set_mode("OFFBOARD") == ACCEPTED
    flight.run(15.0, target=target)
    assert np.linalg.norm(flight.pos - target.pos_m) < 0.1
    lost_s = flight.t
    flight.run(ap.params["COM_OF_LOSS_T"] + 0.1)
    assert ap.mode == "AUTO.LOITER"
    flight.run(ap.params["SIM_OBL_LAND_T"] - 0.2)
    assert ap.mode == "AUTO.LOITER" and np.linalg.norm(flight.pos - target.pos_m) < 0.05
    flight.run(0.3)
    assert ap.mode == "AUTO.LAND"
    flight.run(60.0, until=lambda f: not f.ap.armed)
    expected_s = (ap.params["COM_OF_LOSS_T"] + ap.params["SIM_OBL_LAND_T"] + Z_M / ap.params["MPC_LAND_SPEED"]
                  + ap.params["COM_DISARM_LAND"])
    assert not ap.armed and flight.t - lost_s == pytest.approx(expected_s, abs=0.5)


@pytest.mark.parametrize("family, radius, alt_max", [("ardupilot", "FENCE_RADIUS", "FENCE_ALT_MAX"),
                                                     ("px4", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST")])
def test_targets_outside_the_fence_are_refused_and_said_once_a_second(family, radius, alt_max):
    flight = _airborne(family)
    ap = flight.ap
    _fence_on(ap)
    r, h = ap.params[radius], ap.params[alt_max]
    assert (r, h) == (2000.0, 100.0)
    beat = 1.0 if family == "ardupilot" else None
    inside = Target(pos_m=_above_home(r * 0.6, r * 0.79, h - 1.0))  # 0.99 r from home
    assert ap.offer_target(inside) and ap.target is inside
    outside = Target(pos_m=_above_home(r * 0.6, r * 0.81))
    for _ in range(3):
        assert not ap.offer_target(outside)
        flight.run(0.3, heartbeat_every_s=beat)
    assert ap.target is inside
    assert [t for t in flight.texts if "fence" in t] == [
        f"Target outside fence: {math.hypot(0.6, 0.81) * r:.0f} m from home > {r:g}"]
    flight.run(0.2, heartbeat_every_s=beat)
    assert not ap.offer_target(Target(pos_m=_above_home(up=h + 1.0)))
    flight.step()
    assert [t for t in flight.texts if "fence" in t][1:] == [
        f"Target outside fence: {h + 1.0:.0f} m above home > {h:g}"]
    # A velocity is no destination: not checked.
    assert ap.offer_target(Target(vel_mps=np.array([1.0, 0.0, 0.0])))
    ap.params.set(radius, 50.0)
    assert not ap.offer_target(Target(pos_m=_above_home(60.0)))
    assert ap.offer_target(Target(pos_m=_above_home(40.0)))


@pytest.mark.parametrize("family, defaults", [("ardupilot", {"FENCE_ENABLE": 0, "FENCE_RADIUS": 150.0}),
                                              ("px4", {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 0.0})])
def test_the_fence_ships_off_as_the_firmware_and_switches_on(family, defaults):
    ap = _airborne(family).ap
    assert {name: ap.params[name] for name in defaults} == defaults
    assert ap.offer_target(Target(pos_m=_above_home(9000.0, 0.0, 900.0)))
    _fence_on(ap)
    assert not ap.offer_target(Target(pos_m=_above_home(9000.0, 0.0, 900.0)))


@pytest.mark.parametrize("family", ["ardupilot", "px4"])
def test_takeoff_above_the_fence_altitude_is_denied(family):
    flight = Flight(family)
    ap = flight.ap
    _fence_on(ap)
    if family == "ardupilot":
        ap.set_mode("GUIDED")
    ap.arm(True, force=False)
    alt_max = ap.fence_limits_m()[1]
    home_amsl = 0.0 if family == "ardupilot" else 488.0  # PX4's param7 is AMSL
    assert ap.takeoff(home_amsl + alt_max + 5.0, home_amsl) == DENIED
    assert any(text.startswith("Takeoff denied") and "fence" in text for _, text in ap.events)
    assert ap.landed_state == LandedState.ON_GROUND
    assert ap.takeoff(home_amsl + alt_max - 5.0, home_amsl) == ACCEPTED


def test_new_parameters_are_bounded_like_their_autopilots():
    copter = make_autopilot("ardupilot", system_id=1, home_enu_m=HOME_M).params
    assert (copter["FS_GCS_ENABLE"], copter["FS_GCS_TIMEOUT"], copter["MAV_GCS_SYSID"]) == (5, 5.0, 255)
    # The firmware's types: ArduPilot's AP_Int8 and AP_Int16 parameters travel as INT8 and INT16.
    assert {name: copter.spec(name).param_type for name in ("FS_GCS_ENABLE", "FENCE_ENABLE", "DISARM_DELAY",
                                                            "MAV_SYSID", "MAV_GCS_SYSID", "ANGLE_MAX")} == {
        "FS_GCS_ENABLE": M.MAV_PARAM_TYPE_INT8, "FENCE_ENABLE": M.MAV_PARAM_TYPE_INT8,
        "DISARM_DELAY": M.MAV_PARAM_TYPE_INT8, "MAV_SYSID": M.MAV_PARAM_TYPE_INT16,
        "MAV_GCS_SYSID": M.MAV_PARAM_TYPE_INT16, "ANGLE_MAX": M.MAV_PARAM_TYPE_INT16}
    assert "SYSID_THISMAV" not in copter and "SYSID_MYGCS" not in copter  # ArduCopter 4.7 renamed them
    assert copter.set("ANGLE_MAX", 3000.4) == 3000.0
    for name, bad in (("FS_GCS_TIMEOUT", 1.0), ("FS_GCS_ENABLE", 8), ("FENCE_RADIUS", 20.0),
                      ("FENCE_ALT_MAX", 5.0), ("MAV_GCS_SYSID", 0)):
        with pytest.raises(ValueError):
            copter.set(name, bad)
    px4 = make_autopilot("px4", system_id=1, home_enu_m=HOME_M).params
    with pytest.raises(ValueError):
        px4.set("GF_MAX_HOR_DIST", -1.0)


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_the_personality_sets_the_parameters_its_family_facts_name(family):
    ap = make_autopilot(family, system_id=7, home_enu_m=np.zeros(3))
    facts = ap.facts
    assert ap.family == facts.name and ap.mode == facts.boot_mode
    assert ap.params[facts.sysid_param] == 7
    relied_on = [facts.tilt, facts.setpoint_timeout] + (
        [px4.TAKEOFF_SPEED] if family == "px4" else [ardupilot.GCS_FAILSAFE_TIMEOUT, ardupilot.GCS_SYSID])
    for param in relied_on:
        assert ap.params[param.name] == param.default
    for group in facts.stream_groups:
        assert group.rate_param in ap.params


HOME_AMSL_M = 488.0  # PX4's NAV_TAKEOFF param7 is AMSL


def test_px4_takes_off_below_home_as_the_firmware_does_staying_where_it_is():
    # Navigator's Takeoff::set_takeoff_position: never down, so a takeoff to where it stands; it waits in
    # AUTO.TAKEOFF until COM_DISARM_PRFLT disarms it, then shows the mode chosen before (its boot mode, AUTO.LOITER).
    flight = Flight("px4")
    ap = flight.ap
    assert ap.arm(True, force=False) == ACCEPTED
    assert ap.takeoff(HOME_AMSL_M - 5.0, HOME_AMSL_M) == ACCEPTED
    flight.run(3.0)
    assert "Already higher than takeoff altitude" in flight.texts
    assert ap.mode == "AUTO.TAKEOFF" and ap.landed_state == LandedState.ON_GROUND and flight.pos[2] == 0.0
    flight.run(ap.params["COM_DISARM_PRFLT"])
    assert not ap.armed and ap.mode == "AUTO.LOITER"


def test_px4_takes_a_takeoff_disarmed_and_in_the_air():
    flight = Flight("px4")
    ap = flight.ap
    assert ap.takeoff(HOME_AMSL_M + 5.0, HOME_AMSL_M) == ACCEPTED  # disarmed: AUTO.TAKEOFF waits
    flight.run(2.0)
    assert ap.mode == "AUTO.TAKEOFF" and not ap.armed and flight.pos[2] == 0.0
    assert ap.arm(True, force=False) == ACCEPTED
    flight.run(20.0, until=lambda f: f.ap.mode == "AUTO.LOITER")
    assert flight.pos[2] == pytest.approx(5.0, abs=0.35)
    assert ap.takeoff(HOME_AMSL_M + 8.0, HOME_AMSL_M) == ACCEPTED  # in the air: climbs on
    assert ap.landed_state == LandedState.IN_AIR
    flight.run(20.0, until=lambda f: f.ap.mode == "AUTO.LOITER")
    assert flight.pos[2] == pytest.approx(8.0, abs=0.35)


def _taking_off_to_5_m(family: str) -> Flight:
    """A vehicle of ``family`` armed on the ground (in GUIDED for ArduCopter) whose NAV_TAKEOFF to 5 m was accepted."""
    flight = Flight(family)
    ap = flight.ap
    if family == "ardupilot":
        ap.set_mode("GUIDED")
    ap.arm(True, force=False)
    assert ap.takeoff(HOME_AMSL_M + 5.0 if family == "px4" else 5.0, HOME_AMSL_M if family == "px4" else 0.0) \
        == ACCEPTED
    return flight


@pytest.mark.parametrize("family, spool_param", [("px4", "COM_SPOOLUP_TIME"), ("ardupilot", "MOT_SPOOL_TIME")])
def test_a_takeoff_spools_up_on_the_ground_first(family, spool_param):
    # The firmware reports ON_GROUND, then TAKEOFF, IN_AIR, LANDING and ON_GROUND again.
    flight = _taking_off_to_5_m(family)
    ap = flight.ap
    states = []
    spool_s = ap.params[spool_param]
    while flight.t < 20.0 and ap.armed:
        if not states or states[-1][1] != ap.landed_state:
            states.append((flight.t, ap.landed_state))
        if ap.landed_state == LandedState.IN_AIR and ap.mode not in ("LAND", "AUTO.LAND") and \
                flight.pos[2] > 4.7:
            ap.land()
        flight.step()
    assert [state for _, state in states] == [LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.IN_AIR,
                                              LandedState.LANDING, LandedState.ON_GROUND]
    assert states[1][0] == pytest.approx(spool_s, abs=2 * DT_S)


def test_px4_takes_any_mode_disarmed_and_offboard_armed_only_with_setpoints():
    flight = Flight("px4")
    ap = flight.ap
    assert ap.set_mode("AUTO.LOITER") == ACCEPTED
    assert ap.set_mode("OFFBOARD") == ACCEPTED and ap.mode == "OFFBOARD"  # no setpoints, disarmed
    assert ap.set_mode("POSCTL") == ACCEPTED
    ap.arm(True, force=False)
    assert ap.set_mode("OFFBOARD") == M.MAV_RESULT_TEMPORARILY_REJECTED  # armed: it cannot run without them


def test_px4_returns_to_the_mode_the_user_chose_after_landing():
    # UserModeIntention::onDisarm: after a NAV_LAND from OFFBOARD, the heartbeat shows OFFBOARD again.
    flight = _airborne("px4")
    ap = flight.ap
    assert ap.mode == "OFFBOARD"
    ap.land()
    flight.run(60.0, target=Target(pos_m=_above_home()), until=lambda f: not f.ap.armed)
    assert not ap.armed and ap.mode == "OFFBOARD"


@pytest.mark.parametrize("family, expected_s", [
    # ArduCopter: 0.5 s spool-up, then WPNAV_ACCEL_Z 1 m/s² up and down to 5 m (peak sqrt(5) m/s < WPNAV_SPEED_UP).
    ("ardupilot", 0.5 + math.sqrt(5.0) + (math.sqrt(5.0) - 1.0)),
    # PX4: 1 s spool-up, MPC_TKO_SPEED 1.5 m/s reached over MPC_TKO_RAMP_T 3 s (0.5 m/s²), cruise, slow down.
    ("px4", 1.0 + 3.0 + 0.5 / 1.5 + (1.5 - math.sqrt(0.5)) / 0.5)])
def test_a_takeoff_climbs_at_the_firmware_acceleration(family, expected_s):
    flight = _taking_off_to_5_m(family)
    flight.run(20.0, until=lambda f: f.pos[2] - HOME_M[2] >= 4.5)
    assert flight.t == pytest.approx(expected_s, abs=0.1)


def test_px4_hold_during_a_takeoff_climb_goes_on_to_the_takeoff_altitude():
    # MAVSDK's goto example switches to Hold a second after its takeoff: the climb must not stop there.
    flight = Flight("px4")
    ap = flight.ap
    assert ap.arm(True, force=False) == ACCEPTED
    assert ap.takeoff(HOME_AMSL_M + 10.0, HOME_AMSL_M) == ACCEPTED
    flight.run(ap.params["COM_SPOOLUP_TIME"] + 2.0)
    assert 0.5 < flight.pos[2] < 5.0  # climbing, far from 10 m
    assert ap.set_mode("AUTO.LOITER") == ACCEPTED
    flight.run(15.0)
    assert ap.mode == "AUTO.LOITER" and flight.pos[2] == pytest.approx(10.0, abs=0.1)
    assert ap.landed_state == LandedState.IN_AIR


def test_px4_reposition_switches_to_hold_and_flies_to_the_point():
    flight = Flight("px4")
    ap = flight.ap
    assert ap.arm(True, force=False) == ACCEPTED
    assert ap.takeoff(HOME_AMSL_M + 5.0, HOME_AMSL_M) == ACCEPTED
    flight.run(10.0)
    goal = HOME_M + np.array([30.0, 40.0, 20.0])
    assert ap.reposition(goal, None, change_mode=False) == M.MAV_RESULT_UNSUPPORTED  # Commander wants the flag
    assert ap.reposition(goal, 4.0, change_mode=True) == ACCEPTED
    assert ap.mode == "AUTO.LOITER"
    flight.run(5.0)
    assert 5.0 < np.linalg.norm(flight.pos - HOME_M) < 45.0  # on its way at about 4 m/s, not there at once
    flight.run(15.0)
    np.testing.assert_allclose(flight.pos, goal, atol=0.05)
    flight.run(3.0)
    np.testing.assert_allclose(flight.pos, goal, atol=0.05)  # and holds there


def test_arducopter_reposition_is_a_guided_destination():
    flight = Flight("ardupilot")
    ap = flight.ap
    goal = _above_home(15.0) + np.array([20.0, 0.0, 0.0])
    assert ap.reposition(goal, None, change_mode=False) == DENIED  # not in GUIDED, no mode-change flag
    flight.in_guided_at(_above_home())
    assert ap.reposition(goal, None, change_mode=False) == ACCEPTED
    flight.run(20.0, heartbeat_every_s=1.0)
    np.testing.assert_allclose(flight.pos, goal, atol=0.05)
    assert ap.mode == "GUIDED"


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
@pytest.mark.parametrize("seed", range(4))
def test_the_quick_tick_of_an_airborne_external_vehicle_flies_as_the_full_tick(family, seed):
    # Two vehicles given the same inputs, one ticked by update (which takes its quick path when it can), one by
    # the full state machine: setpoint streams that stop (offboard loss, guided timeout), a GCS that falls
    # silent (GCS failsafe), mode changes and landings; they must fly, say and decide the same.
    quick, full = _airborne(family), _airborne(family)
    def full_tick(now_s: float, view: VehicleView, ap: Autopilot = full.ap):
        ap._now_s, ap._view = now_s, view  # as update, which then takes the quick path or this one
        return ap._update(now_s, view)

    full.ap.update = full_tick  # type: ignore[method-assign]
    rng = np.random.default_rng(seed)
    feeding, beating = True, True
    for _ in range(3000):
        if rng.random() < 0.01:
            feeding = not feeding
        if rng.random() < 0.005:
            beating = not beating
        action = rng.random()
        position = _above_home(*rng.normal(scale=3.0, size=2), Z_M + rng.normal())
        velocity = rng.normal(size=3)
        for flight in (quick, full):
            ap = flight.ap
            if beating and round(flight.t / DT_S) % 50 == 0:
                ap.heard_heartbeat(GCS)
            if feeding and round(flight.t / DT_S) % 2 == 0:
                ap.offer_target(Target(pos_m=position) if action < 0.5 else Target(vel_mps=velocity))
            if action < 0.002:
                ap.set_mode(ap.facts.external_mode)
            elif action < 0.003:
                ap.land()
            elif action < 0.004 and not ap.armed:
                ap.arm(True, force=True)
                ap.takeoff(math.nan if family == "px4" else Z_M, 0.0)
            elif action < 0.005:
                ap.params.set("FS_GCS_ENABLE" if family == "ardupilot" else px4.OFFBOARD_LOSS_TIMEOUT.name, 1)
            flight.step()
        assert quick.texts == full.texts
        np.testing.assert_array_equal(quick.pos, full.pos)
        assert (quick.ap.mode, quick.ap.landed_state, quick.ap.armed) == (full.ap.mode, full.ap.landed_state,
                                                                           full.ap.armed)
    assert len(full.texts) > 3  # the script made things happen
