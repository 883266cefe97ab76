"""The dashboard: frames from synthetic snapshots (no network), layout on small terminals, colours,
and snapshots taken from real Vehicle objects fed with MAVLink messages."""
from __future__ import annotations

import asyncio
import io

import numpy as np
import pytest
from rich.console import Console

from gcs.flight.adapters import adapter_for
from gcs.display.dashboard import Dashboard, Frame, render_dashboard, vehicle_table
from gcs.flight.fleet_view import FleetObserver, FleetSnapshot, FlightStatus, VehicleRow, status_line
from gcs.scenarios.scenario import load_scenario
from gcs.flight.vehicle import Vehicle
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, enu_to_geodetic
from protocol.link_stats import LinkStats
from protocol.modes import px4_custom_mode

MODES = ("OFFBOARD", "OFFBOARD", "AUTO.RTL", "OFFBOARD", "AUTO.LOITER", "OFFBOARD", "OFFBOARD")


def _row(i: int, **changes: object) -> VehicleRow:
    fields: dict[str, object] = dict(
        index=i, label=str(i + 1), system_id=i + 1, autopilot="PX4", leader=i == 0, lost=False, mode=MODES[i],
        mode_alert=MODES[i] != "OFFBOARD", armed=True, landed="air", active=True,
        pos_m=(100.0 + 20.0 * i, 50.0 + 7.0 * i, 10.0), speed_mps=1.5, altitude_error_m=0.1,
        leader_distance_m=None if i == 0 else 20.0 * i, neighbours=((str(i + 2), 20.3),), heartbeat_age_s=0.3,
        message_rate_hz=55.0, loss_pct=0.0, dropped=0, battery_pct=90 - i, battery_v=16.1, statustext=f"message of {i + 1}",
        statustext_severity=M.MAV_SEVERITY_INFO)
    fields.update(changes)
    return VehicleRow(**fields)  # type: ignore[arg-type]


def _snapshot(rows: tuple[VehicleRow, ...]) -> FleetSnapshot:
    return FleetSnapshot(
        scenario="paper-seven-continuous", phase="formation", vehicles=rows, formation_time_s=321.0,
        vehicle_time_s=345.6, speedup=19.7, target_m=(400.0, 300.0, 10.0), obstacles_m=((250.0, 120.0, 10.0),),
        leader_target_m=310.2, min_pair_m=19.1, min_obstacle_m=30.4, steady=True, setpoint_rate_hz=20.0,
        z_d_m=10.0, altitude_tolerance_m=0.5, safety_distance_m=10.0, obstacle_clearance_m=15.0)


SEVEN = _snapshot(tuple(_row(i) for i in range(7)))


def _text(frame: Frame, width: int, height: int) -> str:
    console = Console(record=True, width=width, height=height, file=io.StringIO())
    console.print(frame)
    return console.export_text()


def _row_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if "PX4" in line or "OFFBOARD" in line or "AUTO." in line]


def test_dropped_frames_show_in_the_link_cell_only_when_there_are_some():
    rows = tuple(_row(i, dropped=25_000 if i == 0 else 0) for i in range(7))
    text = _text(render_dashboard(_snapshot(rows), width=200, height=50), 200, 50)
    lines = _row_lines(text)
    assert "25000 dropped" in lines[0]
    assert all("dropped" not in line for line in lines[1:])


def test_frame_for_seven_vehicles_has_every_row_the_panel_and_the_map():
    text = _text(render_dashboard(SEVEN, width=180, height=50), 180, 50)
    rows = _row_lines(text)
    assert len(rows) == 7
    for i, line in enumerate(rows):
        assert line.split()[0] == str(i + 1)
        assert MODES[i] in line and f"message of {i + 1}" in line and f"{90 - i}%" in line
    assert "leader" in rows[0] and all("member" in line for line in rows[1:])
    for needle in ("paper-seven-continuous", "19.7x", "min pair", "steady (100 s)", "20.0 Hz per vehicle",
                   "map (north up)", "L leader  X target  O obstacle"):
        assert needle in text
    assert len(text.splitlines()) <= 50


def test_small_terminal_drops_the_map_not_the_table():
    text = _text(render_dashboard(SEVEN, width=80, height=15), 80, 15)
    assert len(_row_lines(text)) == 7
    assert "map (north up)" not in text
    assert "min pair" in text
    assert all(len(line) <= 80 for line in text.splitlines())


def test_narrow_terminal_drops_columns_least_important_first():
    lines = vehicle_table(SEVEN, width=60)
    header = "".join(text for text, _ in lines[0])
    assert header.split()[:2] == ["sys", "mode"]
    assert "battery" not in header and "autopilot" not in header
    assert all(sum(len(text) for text, _ in line) <= 60 for line in lines)
    assert len(lines) == 2 + 7


def _style_of(frame: Frame, needle: str) -> str:
    for line in frame.lines:
        for text, style in line:
            if needle in text:
                return style
    raise AssertionError(f"{needle!r} not in the frame")


def test_colours_mark_too_close_stale_links_failsafes_and_low_batteries():
    rows = (_row(0, neighbours=(("2", 7.5),)), _row(1, heartbeat_age_s=3.0), _row(2, battery_pct=12),
            _row(3, heartbeat_age_s=None))
    frame = render_dashboard(_snapshot(rows), width=200, height=40)
    assert "red" in _style_of(frame, "2:7.5")  # closer than the 10 m safety distance
    assert "yellow" in _style_of(frame, " 3.0s")  # stale, not yet lost
    assert "red" in _style_of(frame, " 12%")
    assert "red" in _style_of(frame, "no heartbeat")
    assert "red" in _style_of(frame, "AUTO.RTL")  # a failsafe mode during the formation
    assert "green" in _style_of(frame, "OFFBOARD")
    assert _style_of(frame, "19.1") == ""  # the closest pair so far keeps the 10 m safety distance


def test_a_closest_pair_under_the_safety_distance_is_red():
    snapshot = _snapshot(tuple(_row(i) for i in range(3)))
    closer = FleetSnapshot(**{**snapshot.__dict__, "min_pair_m": 8.25})
    assert "red" in _style_of(render_dashboard(closer, width=200, height=40), "8.2")


def test_a_lost_vehicle_and_a_new_leader_are_shown():
    from gcs.flight.fleet_view import status_line

    rows = (_row(0, leader=False, lost=True, active=False), _row(1, leader=True, leader_distance_m=None), _row(2))
    snapshot = _snapshot(rows)
    frame = render_dashboard(snapshot, width=200, height=40)
    assert "red" in _style_of(frame, "lost")
    assert "lost 1" in status_line(snapshot)


def test_an_empty_fleet_renders():
    empty = FleetSnapshot(
        scenario="paper-case1", phase="connecting", vehicles=(), formation_time_s=None, vehicle_time_s=None,
        speedup=None, target_m=(200.0, 300.0, 10.0), obstacles_m=(), leader_target_m=None, min_pair_m=None,
        min_obstacle_m=None, steady=None, setpoint_rate_hz=None, z_d_m=10.0, altitude_tolerance_m=0.5,
        safety_distance_m=10.0, obstacle_clearance_m=15.0)
    text = _text(render_dashboard(empty, width=120, height=30), 120, 30)
    assert "connecting" in text
    assert status_line(empty) == "connecting..."


def _vehicle(scenario, sysid: int, pos_enu_m: np.ndarray) -> Vehicle:
    """A bound PX4 vehicle at ``pos_enu_m`` of the fleet frame, from the messages an autopilot sends."""
    origin = GeoPoint(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    vehicle = Vehicle(f"test {sysid}", fleet_origin=origin, expected_system_id=sysid)
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)

    def decoded(msg):
        return M.MAVLink(None).decode(bytearray(msg.pack(mav)))

    armed = M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    vehicle.bind(decoded(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, armed,
                                                     px4_custom_mode("OFFBOARD"), M.MAV_STATE_ACTIVE, 3)))
    lat, lon, alt = enu_to_geodetic(np.zeros(3), origin)
    vehicle.receive(decoded(M.MAVLink_gps_global_origin_message(int(lat * 1e7), int(lon * 1e7), int(alt * 1e3))))
    north, east, down = pos_enu_m[1], pos_enu_m[0], -pos_enu_m[2]
    vehicle.receive(decoded(M.MAVLink_local_position_ned_message(1000, north, east, down, 0.0, 1.0, 0.0)))
    vehicle.receive(decoded(M.MAVLink_sys_status_message(0, 0, 0, 0, 16100, 0, 87, 0, 0, 0, 0, 0, 0)))
    vehicle.receive(decoded(M.MAVLink_statustext_message(M.MAV_SEVERITY_WARNING, b"Low battery soon")))
    vehicle.receive(decoded(M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_IN_AIR)))
    return vehicle


def test_snapshot_from_vehicles_fed_with_mavlink():
    scenario = load_scenario("paper-three-continuous")

    async def body() -> FleetSnapshot:
        positions = [np.array([30.0, 40.0, 10.0]), np.array([30.0, 60.0, 10.0]), np.array([130.0, 40.0, 10.0])]
        vehicles = [_vehicle(scenario, 1 + i, p) for i, p in enumerate(positions)]
        stats = [LinkStats(lambda: 0.0) for _ in vehicles]
        status = FlightStatus(scenario, phase="formation", vehicles=vehicles,
                              adapters=[adapter_for(v) for v in vehicles], link_stats=stats)
        snapshot = FleetObserver(clock=lambda: 0.0).snapshot(status)
        for v in vehicles:
            await v.aclose()
        return snapshot

    snapshot = asyncio.run(body())
    leader, near, far = snapshot.vehicles
    assert leader.leader and leader.mode == "OFFBOARD" and not leader.mode_alert and leader.autopilot == "PX4"
    assert near.pos_m == pytest.approx((30.0, 60.0, 10.0), abs=0.05)
    assert near.leader_distance_m == pytest.approx(20.0, abs=0.05)
    assert [label for label, _ in leader.neighbours] == ["2"]  # system 3 is 100 m away, beyond r^α
    assert far.neighbours == ()
    assert near.speed_mps == pytest.approx(1.0)
    assert (near.battery_pct, near.battery_v, near.landed) == (87, pytest.approx(16.1), "air")
    assert near.statustext == "Low battery soon" and near.statustext_severity == M.MAV_SEVERITY_WARNING
    assert snapshot.leader_target_m is not None and snapshot.target_m is not None


def test_dashboard_follows_a_status_from_the_event_loop_and_draws_the_last_frame():
    console = Console(record=True, width=120, height=30, file=io.StringIO(), force_terminal=True)
    status = FlightStatus(load_scenario("paper-case1"), phase="connecting")

    async def body() -> None:
        task = asyncio.get_running_loop().create_task(Dashboard(console, refresh_hz=50.0).follow(status))
        await asyncio.sleep(0.05)
        status.phase = "landed"
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(body())
    text = console.export_text()
    assert "connecting" in text and "landed" in text


def test_live_tracks_show_on_the_map_with_heading_and_in_the_panel_with_speed_and_age():
    from gcs.environment.tracks import TrackView
    aircraft = TrackView(source="adsb", ident=0xA1B2C3, callsign="DEHBX", pos_m=(200.0, 100.0, 10.0),
                         vel_mps=(0.0, 7.0, 0.0), age_s=3.5)
    vehicle = TrackView(source="global-position", ident=60, callsign="", pos_m=(180.0, 80.0, 10.0),
                        vel_mps=(-4.9, 0.0, 0.0), age_s=0.1)
    live = FleetSnapshot(**{**SEVEN.__dict__, "tracks": (aircraft, vehicle), "target_lost": True})
    text = _text(render_dashboard(live, width=180, height=50), 180, 50)
    assert "aircraft   A1B2C3 DEHBX 7.0 m/s, age 3.5 s" in text
    assert "vehicle    sys 60 4.9 m/s, age 0.1 s" in text
    assert "LOST: the leader holds" in text
    assert "A aircraft  V vehicle" in text
    assert "↑" in text and "←" in text  # the aircraft flies north, the vehicle west
    assert "LOST" not in _text(render_dashboard(SEVEN, width=180, height=50), 180, 50)
