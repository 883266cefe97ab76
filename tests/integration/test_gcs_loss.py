"""The ground station dies mid-formation: every vehicle's own failsafe holds it, then lands it.

A mixed fleet (PX4 and ArduPilot) flies the paper's three-robot swarm under ``gcs run``; a
few seconds into the formation the ground station is killed (SIGKILL: no landing command,
no goodbye). A listener on the fleet's ``--out`` port, which sends nothing (so it feeds no
GCS failsafe), then watches every vehicle: PX4 loses its offboard stream and holds
(AUTO.LOITER) before landing (COM_OF_LOSS_T, SIM_OBL_LAND_T); ArduCopter holds its last
GUIDED target until its GCS heartbeat is FS_GCS_TIMEOUT old, then lands (with its 4 s
pause). Each must stay near where it was, land, disarm within its timeouts, and no pair
may come closer than the scenario's safety distance meanwhile.
"""
from __future__ import annotations

import asyncio
import itertools
import math
import subprocess
import sys
from dataclasses import dataclass, field

import numpy as np
import pytest

from gcs.flight.demo import free_udp_base
from gcs.scenarios.scenario import load_scenario
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint, geodetic_to_enu
from protocol.link import open_link
from sitl_sim.autopilot import FAILSAFE_LAND_PAUSE_S, make_autopilot

pytestmark = pytest.mark.slow

SWARM = "paper-three-continuous"
AUTOPILOTS = ("px4", "ardupilot", "ardupilot")
SPEEDUP = "10"
FORMATION_BEFORE_KILL_S = 5.0  # sim time of formation flight before the ground station dies
# How far a holding vehicle may wander from where it was when the GCS died: 0.8-1.0 m measured
# (2026-12-23, load 5 on two cores), plus 0.5 m for the machine; the README quotes this bound.
HOLD_DRIFT_M = 1.5
DEADLINE_MARGIN_S = 3.0  # sim time allowed beyond the sum of the family's timeouts
WALL_TIMEOUT_S = 45.0


@dataclass
class Track:
    """What the listener saw of one vehicle (sim time s, fleet-frame ENU m)."""

    family: str
    samples: list[tuple[float, np.ndarray, float]] = field(default_factory=list)  # (t, pos, height above home)
    time_s: float = 0.0
    armed: bool = True
    disarmed_at_s: float | None = None
    texts: list[str] = field(default_factory=list)

    @property
    def pos_m(self) -> np.ndarray | None:
        return self.samples[-1][1] if self.samples else None


class Listener:
    """Every vehicle's telemetry on the ``--out`` port, by system id; sends nothing."""

    def __init__(self, origin: GeoPoint, sysids: dict[int, str]) -> None:
        self.origin = origin
        self.tracks = {sysid: Track(family) for sysid, family in sysids.items()}
        self.watching_from_s: float | None = None
        self.min_pair_m = math.inf
        self.closest: tuple[float, int, int] | None = None

    @property
    def now_s(self) -> float:
        return max(track.time_s for track in self.tracks.values())

    def on_message(self, msg) -> None:
        track = self.tracks.get(msg.get_srcSystem())
        if track is None:
            return
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            t = msg.time_boot_ms / 1000
            track.time_s = max(track.time_s, t)
            pos = geodetic_to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, self.origin).reshape(3)
            track.samples.append((t, pos, msg.relative_alt * 1e-3))
            if self.watching_from_s is not None:
                self.check_pairs()
        elif kind == "HEARTBEAT":
            armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            if track.armed and not armed:
                track.disarmed_at_s = track.time_s
            track.armed = armed
        elif kind == "STATUSTEXT":
            track.texts.append(msg.text)

    def check_pairs(self) -> None:
        """Update the closest pair from every vehicle's latest position."""
        positions = [track.pos_m for track in self.tracks.values()]
        if any(p is None for p in positions):
            return
        for (i, a), (j, b) in itertools.combinations(enumerate(positions), 2):
            d = float(np.linalg.norm(a - b))
            if d < self.min_pair_m:
                self.min_pair_m, self.closest = d, (self.now_s, i, j)

    async def until(self, condition, *, timeout_s: float, what: str) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not condition():
            if loop.time() > deadline:
                raise AssertionError(f"{what} not seen within {timeout_s:g} s of wall time; "
                                     f"vehicle time {self.now_s:.1f} s")
            await asyncio.sleep(0.02)


def _deadline_s(family: str, height_m: float) -> tuple[float, float]:
    """(hold before descending, GCS death to disarmed) of ``family`` with its default parameters, s."""
    params = make_autopilot(family, system_id=1, home_enu_m=np.zeros(3)).params
    if family == "px4":
        hold = params["COM_OF_LOSS_T"] + params["SIM_OBL_LAND_T"]
        return hold, hold + height_m / params["MPC_LAND_SPEED"] + params["COM_DISARM_LAND"]
    hold = params["FS_GCS_TIMEOUT"] + FAILSAFE_LAND_PAUSE_S
    return hold, hold + height_m / (params["LAND_SPEED"] / 100) + params["DISARM_DELAY"]


def test_killing_the_ground_station_mid_formation_every_vehicle_holds_then_lands(sitl, processes):
    scenario = load_scenario(SWARM)
    origin = GeoPoint(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    out_port = free_udp_base(1)
    listener = Listener(origin, {1 + i: family for i, family in enumerate(AUTOPILOTS)})

    gcs: subprocess.Popen[str] | None = None

    async def body() -> float:
        nonlocal gcs
        link = await open_link(f"udpin:127.0.0.1:{out_port}", source_system=250, source_component=1,
                               on_message=listener.on_message)
        try:
            fleet = sitl("--scenario", SWARM, "--autopilot", ",".join(AUTOPILOTS), "--speedup", SPEEDUP,
                         "--out", f"udp:127.0.0.1:{out_port}", count=len(AUTOPILOTS))
            # No --no-dashboard: on a pipe it prints the status lines that say the formation has begun.
            gcs = subprocess.Popen([sys.executable, "-m", "gcs", "run", SWARM, "--base-port", str(fleet.base_port)],
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                   text=True)
            processes.append(gcs)
            assert gcs.stdout is not None
            while True:  # status lines, twice a second
                line = await asyncio.wait_for(asyncio.to_thread(gcs.stdout.readline), WALL_TIMEOUT_S)
                assert line, f"gcs run ended before its formation started (exit {gcs.poll()})"
                if line.startswith("formation") and "t " in line:
                    break
            started_s = listener.now_s
            await listener.until(lambda: listener.now_s >= started_s + FORMATION_BEFORE_KILL_S,
                                 timeout_s=WALL_TIMEOUT_S, what="formation flight")
            gcs.kill()
            gcs.wait()
            killed_s = listener.watching_from_s = listener.now_s
            listener.check_pairs()
            longest = max(_deadline_s(f, scenario.z_d_m)[1] for f in AUTOPILOTS) + DEADLINE_MARGIN_S
            await listener.until(lambda: all(not t.armed for t in listener.tracks.values())
                                 or listener.now_s > killed_s + longest,
                                 timeout_s=WALL_TIMEOUT_S, what="every vehicle disarmed")
            return killed_s
        finally:
            await link.aclose()
            if gcs is not None and gcs.poll() is None:
                gcs.kill()  # unblocks a pending readline; the ``processes`` fixture reaps both processes

    killed_s = asyncio.run(body())
    for sysid, track in listener.tracks.items():
        name = f"system {sysid} ({track.family})"
        hold_s, disarm_by_s = _deadline_s(track.family, scenario.z_d_m)
        at_kill = [s for s in track.samples if s[0] <= killed_s][-1]
        after = [s for s in track.samples if s[0] > killed_s]
        assert at_kill[2] == pytest.approx(scenario.z_d_m, abs=0.5), f"{name} was not flying at z_d"
        drift = max(float(np.linalg.norm(pos[:2] - at_kill[1][:2])) for _, pos, _ in after)
        assert drift < HOLD_DRIFT_M, f"{name} drifted {drift:.1f} m from where it was"
        holding = [h for t, _, h in after if t < killed_s + hold_s - 1.0]
        assert min(holding) > scenario.z_d_m - 0.5, f"{name} left its altitude before its failsafe said land"
        assert after[-1][2] < 0.3, f"{name} is not on the ground"
        assert track.disarmed_at_s is not None, f"{name} is still armed"
        assert track.disarmed_at_s - killed_s < disarm_by_s + DEADLINE_MARGIN_S, name
        expected = "Failsafe: offboard lost, holding" if track.family == "px4" else "GCS Failsafe"
        assert expected in track.texts, (name, track.texts)
    assert listener.min_pair_m >= scenario.safety_distance_m, listener.closest
