"""Flying an uploaded mission, the uploaded geofence and rally points, on the autopilot state machines
with the kinematic stand-in vehicle of test_autopilot (no physics, no sockets; sim time)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic
from protocol.mission import FENCE, MISSION, RALLY
from sitl_sim.autopilot import ACCEPTED, LandedState, Target
from sitl_sim.mission_runner import item_position_enu
from sitl_sim.mission_server import MissionItem, MissionServer
from tests.sitl_sim.test_autopilot import HOME_M, Flight

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
HOME_ALT_AMSL_M = ORIGIN.alt_m + HOME_M[2]
NAN = math.nan


def item(command: int, east: float = 0.0, north: float = 0.0, up: float = 0.0, *, params=(0.0, 0.0, 0.0, NAN),
         here: bool = False) -> MissionItem:
    """An item at (east, north) of home, ``up`` above it (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT); ``here``: at 0, 0."""
    lat, lon, _ = enu_to_geodetic(HOME_M + np.array([east, north, 0.0]), ORIGIN)
    x, y = (0, 0) if here else (round(float(lat) * 1e7), round(float(lon) * 1e7))
    return MissionItem(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=command, autocontinue=1, params=params,
                       x=x, y=y, z=up)


def waypoint(east: float, north: float, up: float = 10.0, *, hold_s: float = 0.0, radius_m: float = 0.0):
    return item(M.MAV_CMD_NAV_WAYPOINT, east, north, up, params=(hold_s, radius_m, 0.0, NAN))


class MissionFlightStub(Flight):
    """A Flight whose autopilot has a mission store, as the endpoint attaches it."""

    def __init__(self, family: str) -> None:
        super().__init__(family)
        home = enu_to_geodetic(HOME_M, ORIGIN)
        self.store = MissionServer(facts=self.ap.facts.mission,
                                   home=GeoPoint(lat_deg=float(home[0]), lon_deg=float(home[1]),
                                                 alt_m=float(home[2])),
                                   say=self.ap.say)
        self.ap.attach_mission(self.store, lambda it: item_position_enu(it, fleet_origin=ORIGIN,
                                                                         home_alt_amsl_m=HOME_ALT_AMSL_M))
        self.sent: list[tuple[float, object]] = []

    def upload(self, mission_type: int, items: list[MissionItem]) -> None:
        """Store ``items`` as a completed upload does (ArduPilot keeps its home item 0 first)."""
        kept = self.store.items[MISSION][:1] if mission_type == MISSION and self.ap.family == "ardupilot" else []
        self.store.items[mission_type] = kept + items
        self.store._changed(mission_type)
        if mission_type == MISSION:
            self.store.current_seq = 0

    def step(self) -> None:
        super().step()
        if hasattr(self, "sent"):  # Flight's constructor takes a first step before the store is attached
            self.sent += [(self.t, msg) for msg in self.store.poll(self.t)]

    def reached(self) -> list[int]:
        return [msg.seq for _, msg in self.sent if msg.get_type() == "MISSION_ITEM_REACHED"]

    def reached_at(self, seq: int) -> float:
        return next(t for t, msg in self.sent if msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq == seq)

    def last_current(self):
        return [msg for _, msg in self.sent if msg.get_type() == "MISSION_CURRENT"][-1]


SQUARE = [(40.0, 0.0), (40.0, 40.0), (0.0, 40.0)]


def test_px4_mission_from_the_ground_climbs_flies_each_waypoint_in_order_and_holds_at_the_last():
    flight = MissionFlightStub("px4")
    flight.upload(MISSION, [waypoint(e, n) for e, n in SQUARE])
    assert flight.ap.arm(True, force=False) == ACCEPTED
    assert flight.ap.set_mode("AUTO.MISSION") == ACCEPTED
    flight.run(1.5)
    assert np.linalg.norm(flight.pos[:2] - HOME_M[:2]) < 0.01  # climbs straight up first (MIS_TAKEOFF_ALT)
    flight.run(120.0, until=lambda f: f.reached() == [0, 1, 2])
    assert flight.reached() == [0, 1, 2]
    flight.run(10.0)
    # PX4 holds at the last waypoint in AUTO.MISSION; MISSION_CURRENT says COMPLETE, in mission mode.
    assert flight.ap.mode == "AUTO.MISSION" and flight.ap.armed
    assert np.linalg.norm(flight.pos - (HOME_M + [0.0, 40.0, 10.0])) < 0.1
    current = flight.last_current()
    assert (current.seq, current.total, current.mission_state, current.mission_mode) == \
        (2, 3, M.MISSION_STATE_COMPLETE, 1)


def test_px4_waypoint_is_reached_at_its_acceptance_radius_and_after_its_hold_time():
    flight = MissionFlightStub("px4")
    flight.upload(MISSION, [waypoint(40.0, 0.0, hold_s=3.0, radius_m=1.5), waypoint(40.0, 40.0)])
    flight.ap.arm(True, force=False)
    flight.ap.set_mode("AUTO.MISSION")
    arrived: list[float] = []

    def watch(f: MissionFlightStub) -> bool:
        if not arrived and np.linalg.norm(f.pos[:2] - (HOME_M[:2] + [40.0, 0.0])) <= 1.5:
            arrived.append(f.t)
        return bool(f.reached())
    flight.run(60.0, until=watch)
    assert flight.reached() == [0]
    assert flight.reached_at(0) - arrived[0] == pytest.approx(3.0, abs=0.1)


def test_px4_do_change_speed_sets_the_speed_of_the_following_legs():
    flight = MissionFlightStub("px4")
    slow = item(M.MAV_CMD_DO_CHANGE_SPEED, params=(1.0, 2.0, -1.0, 0.0))
    flight.upload(MISSION, [waypoint(0.0, 0.0), slow, waypoint(30.0, 0.0)])
    flight.ap.arm(True, force=False)
    flight.ap.set_mode("AUTO.MISSION")
    flight.run(60.0, until=lambda f: 1 in f.reached())
    flight.run(5.0)
    assert math.hypot(*flight.vel[:2]) == pytest.approx(2.0, abs=0.05)
    flight.run(60.0, until=lambda f: 2 in f.reached())
    assert flight.reached() == [0, 1, 2]  # the DO item is reported too


def test_px4_pause_in_hold_and_resume_at_the_current_waypoint():
    flight = MissionFlightStub("px4")
    flight.upload(MISSION, [waypoint(e, n) for e, n in SQUARE])
    flight.ap.arm(True, force=False)
    flight.ap.set_mode("AUTO.MISSION")
    flight.run(120.0, until=lambda f: f.reached() == [0])
    flight.run(3.0)
    assert flight.ap.set_mode("AUTO.LOITER") == ACCEPTED
    flight.run(5.0)
    paused_at = flight.pos.copy()
    flight.run(5.0)
    assert np.linalg.norm(flight.pos - paused_at) < 0.01
    current = flight.last_current()
    assert (current.seq, current.mission_state) == (1, M.MISSION_STATE_PAUSED)
    assert flight.ap.set_mode("AUTO.MISSION") == ACCEPTED
    flight.run(120.0, until=lambda f: f.reached() == [0, 1, 2])
    assert flight.reached() == [0, 1, 2]


def test_px4_mission_start_arms_and_an_rtl_item_switches_to_auto_rtl():
    flight = MissionFlightStub("px4")
    flight.upload(MISSION, [waypoint(20.0, 0.0), item(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    assert flight.ap.start_mission(0.0) == ACCEPTED
    assert flight.ap.armed and flight.ap.mode == "AUTO.MISSION"
    flight.run(120.0, until=lambda f: f.ap.mode == "AUTO.RTL")
    assert flight.reached() == [0]
    flight.run(200.0, until=lambda f: not f.ap.armed)
    assert not flight.ap.armed and np.linalg.norm(flight.pos[:2] - HOME_M[:2]) < 0.1


def test_mission_start_without_a_mission_is_refused_as_each_family_refuses_it():
    px4 = MissionFlightStub("px4")
    assert px4.ap.start_mission(0.0) == M.MAV_RESULT_DENIED and not px4.ap.armed
    copter = MissionFlightStub("ardupilot")
    assert copter.ap.start_mission(0.0) == M.MAV_RESULT_FAILED


def test_copter_auto_on_the_ground_needs_a_takeoff_item_and_waits_for_mission_start():
    flight = MissionFlightStub("ardupilot")
    flight.upload(MISSION, [waypoint(20.0, 0.0)])
    assert flight.ap.set_mode("GUIDED") == ACCEPTED and flight.ap.arm(True, force=False) == ACCEPTED
    assert flight.ap.set_mode("AUTO") == M.MAV_RESULT_FAILED
    assert "Auto: Missing Takeoff Cmd" in flight.texts + [text for _, text in flight.ap.events]
    flight.upload(MISSION, [item(M.MAV_CMD_NAV_TAKEOFF, up=10.0, here=True), waypoint(20.0, 0.0),
                            waypoint(20.0, 20.0), item(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    assert flight.ap.set_mode("AUTO") == ACCEPTED
    flight.run(3.0)
    assert flight.pos[2] == 0.0 and flight.ap.armed  # auto_armed is not set without the throttle
    assert flight.ap.start_mission(0.0) == ACCEPTED
    flight.run(200.0, until=lambda f: not f.ap.armed)
    # Item 0 is home; the RTL item flies inside AUTO, lands at home, and the mission's end disarms.
    assert flight.reached() == [1, 2, 3, 4]
    assert flight.ap.mode == "AUTO" and not flight.ap.armed
    assert np.linalg.norm(flight.pos - HOME_M) < 0.1
    assert flight.reached_at(4) - flight.reached_at(3) > 10.0 / 0.5  # it landed at LAND_SPEED before item 4


def test_copter_waypoint_radius_is_wpnav_radius_in_3d_and_param2_is_ignored():
    flight = MissionFlightStub("ardupilot")
    flight.upload(MISSION, [item(M.MAV_CMD_NAV_TAKEOFF, up=10.0, here=True), waypoint(40.0, 0.0, radius_m=20.0),
                            waypoint(40.0, 40.0)])
    flight.ap.set_mode("GUIDED")
    flight.ap.arm(True, force=False)
    flight.ap.start_mission(0.0)
    flight.run(120.0, until=lambda f: 2 in f.reached())
    distance = np.linalg.norm(flight.pos - (HOME_M + [40.0, 0.0, 10.0]))
    assert distance <= flight.ap.params["WPNAV_RADIUS"] / 100.0 and distance > 1.0


def test_copter_completed_mission_loiters_in_auto_and_restarts_from_the_first_item():
    flight = MissionFlightStub("ardupilot")
    flight.upload(MISSION, [item(M.MAV_CMD_NAV_TAKEOFF, up=10.0, here=True), waypoint(20.0, 0.0)])
    flight.ap.set_mode("GUIDED")
    flight.ap.arm(True, force=False)
    flight.ap.start_mission(0.0)
    flight.run(60.0, until=lambda f: f.reached() == [1, 2])
    flight.run(5.0)
    assert flight.ap.mode == "AUTO" and flight.ap.armed and flight.ap.landed_state == LandedState.IN_AIR
    assert flight.last_current().mission_state == M.MISSION_STATE_COMPLETE
    flight.ap.set_mode("LOITER")
    flight.ap.set_mode("AUTO")
    flight.run(60.0, until=lambda f: f.reached().count(2) == 2)
    assert flight.reached() == [1, 2, 1, 2]


# ----- the uploaded geofence -----
def circle(east: float, north: float, radius_m: float, *, inclusion: bool = True) -> MissionItem:
    command = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    return item(command, east, north, params=(radius_m, 0.0, 0.0, 0.0))


def airborne_in(flight: MissionFlightStub) -> None:
    """Hovering 10 m above home in OFFBOARD / GUIDED, ready to be sent away."""
    above = HOME_M + np.array([0.0, 0.0, 10.0])
    if flight.ap.family == "ardupilot":
        flight.in_guided_at(above)
        flight.ap.params.set("FS_GCS_ENABLE", 0)  # no more heartbeats from here on
        return
    flight.ap.arm(True, force=False)
    flight.run(1.0, target=Target(pos_m=above))
    flight.ap.set_mode("OFFBOARD")
    flight.run(10.0, target=Target(pos_m=above))


@pytest.mark.parametrize("predict", [0, 1])
def test_px4_breach_of_an_uploaded_inclusion_circle_holds_there_or_before_it_with_gf_predict(predict):
    flight = MissionFlightStub("px4")
    flight.ap.params.set("GF_PREDICT", predict)
    flight.upload(FENCE, [circle(0.0, 0.0, 30.0)])
    airborne_in(flight)
    flight.run(30.0, target=Target(vel_mps=np.array([4.0, 0.0, 0.0])), until=lambda f: f.ap.mode != "OFFBOARD")
    assert flight.ap.mode == "AUTO.LOITER"  # GF_ACTION 2
    assert any(text.startswith("Geofence breached") for text in flight.texts)
    flight.run(5.0)
    # Braking from 4 m/s at MPC_ACC_HOR (3 m/s²) takes 2.7 m: with GF_PREDICT it stops inside.
    assert bool(np.linalg.norm(flight.pos[:2] - HOME_M[:2]) < 30.0) == bool(predict)


def test_copter_uploaded_fence_off_until_fence_enable_then_rtl_on_breach_and_destinations_refused():
    flight = MissionFlightStub("ardupilot")
    flight.upload(FENCE, [circle(0.0, 0.0, 30.0), circle(0.0, 20.0, 5.0, inclusion=False)])
    airborne_in(flight)
    outside = HOME_M + np.array([40.0, 0.0, 10.0])
    assert flight.ap.offer_target(Target(pos_m=outside))  # FENCE_ENABLE 0: not enforced
    flight.ap.params.set("FENCE_ENABLE", 1)
    assert not flight.ap.offer_target(Target(pos_m=HOME_M + np.array([0.0, 20.0, 10.0])))  # in the exclusion
    flight.run(30.0, until=lambda f: f.ap.mode != "GUIDED")
    assert flight.ap.mode == "RTL"  # FENCE_ACTION 1
    assert np.linalg.norm(flight.pos[:2] - HOME_M[:2]) > 30.0  # no prediction: it breached first


# ----- rally points -----
def rally(east: float, north: float) -> MissionItem:
    return item(M.MAV_CMD_NAV_RALLY_POINT, east, north, 15.0)


@pytest.mark.parametrize("family", ["px4", "ardupilot"])
def test_rtl_lands_at_the_closest_of_home_and_the_rally_points(family):
    flight = MissionFlightStub(family)
    flight.upload(RALLY, [rally(100.0, 0.0), rally(0.0, -200.0)])
    airborne_in(flight)
    far = HOME_M + np.array([120.0, 0.0, 10.0])
    flight.run(60.0, target=Target(pos_m=far), until=lambda f: np.linalg.norm(f.pos - far) < 0.1)
    assert flight.ap.return_to_launch() == ACCEPTED
    flight.run(200.0, until=lambda f: not f.ap.armed)
    assert np.linalg.norm(flight.pos[:2] - (HOME_M[:2] + [100.0, 0.0])) < 0.1, flight.texts[-8:]


def test_copter_rally_point_beyond_rally_limit_km_is_passed_over_for_home():
    flight = MissionFlightStub("ardupilot")
    flight.upload(RALLY, [rally(400.0, 0.0)])
    airborne_in(flight)
    assert np.allclose(flight.ap.rtl_destination_m(flight.pos)[:2], HOME_M[:2])
    flight.ap.params.set("RALLY_LIMIT_KM", 0.0)  # no limit: the rally point, unless home is nearer
    assert np.allclose(flight.ap.rtl_destination_m(flight.pos)[:2], HOME_M[:2])
    assert np.allclose(flight.ap.rtl_destination_m(HOME_M + [390.0, 0.0, 10.0])[:2], HOME_M[:2] + [400.0, 0.0],
                       atol=0.01)


def test_px4_takes_offboard_setpoints_outside_the_uploaded_fence_but_refuses_a_reposition_there():
    flight = MissionFlightStub("px4")
    flight.upload(FENCE, [circle(0.0, 0.0, 30.0)])
    airborne_in(flight)
    outside = HOME_M + np.array([40.0, 0.0, 10.0])
    assert flight.ap.offer_target(Target(pos_m=outside))
    assert flight.ap.uploaded_fence_problem(outside, setpoint=False) == \
        "Target outside fence: outside every inclusion zone"


def test_copter_mis_restart_starts_a_paused_mission_again_from_its_first_item():
    flight = MissionFlightStub("ardupilot")
    flight.upload(MISSION, [item(M.MAV_CMD_NAV_TAKEOFF, up=10.0, here=True), waypoint(30.0, 0.0),
                            waypoint(30.0, 30.0)])
    flight.ap.set_mode("GUIDED")
    flight.ap.arm(True, force=False)
    flight.ap.start_mission(0.0)
    flight.run(60.0, until=lambda f: f.reached() == [1, 2])
    flight.ap.set_mode("BRAKE")  # paused at item 3
    flight.ap.params.set("MIS_RESTART", 1)
    flight.ap.set_mode("AUTO")
    flight.run(60.0, until=lambda f: len(f.reached()) == 4)
    assert flight.reached() == [1, 2, 1, 2]  # the takeoff item (already above it) and the first waypoint again
