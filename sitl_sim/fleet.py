"""The SITL fleet: one process, N vehicles, one event loop, sim time paced to wall time.

Every tick (``loop_hz`` of sim time) each autopilot updates on the vehicles' state, the
fleet physics advances one tick in one compiled call, and every endpoint sends what is due.
Packets are handled between ticks as they arrive. Sim time runs ``speedup`` times wall time;
if the machine cannot keep up, sim time slows down (it never skips) and the real-time factor
is reported.
"""
from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from protocol.frames import GeoPoint
from protocol.link import Link, open_link
from protocol.dialect import mavlink
from sitl_sim.autopilot import ParamRejected, VehicleView, make_autopilot
from sitl_sim.control import BacksteppingGains, Reference
from sitl_sim.endpoint import PhysicalState, VehicleEndpoint
from sitl_sim.sim import MIN_STEPS_PER_FASTEST_TIME_CONSTANT, QuadrotorFleet, hover_state

logger = logging.getLogger(__name__)

DEFAULT_LOOP_HZ = 50.0
RTF_REPORT_BELOW = 0.95
RTF_WINDOW_S = 5.0


class FleetError(RuntimeError):
    """The fleet cannot start (a port in use, a bad configuration); the message says which."""


@dataclass(frozen=True, kw_only=True)
class FleetConfig:
    """How to lay out and serve the fleet. Positions are fleet-frame ENU metres."""

    initial_positions_m: np.ndarray
    origin: GeoPoint
    autopilots: tuple[str, ...]
    bind_host: str = "127.0.0.1"
    base_port: int = 14540
    sysid_base: int = 1
    outs: tuple[str, ...] = ()
    speedup: float = 1.0
    physics_hz: float = 400.0
    loop_hz: float = DEFAULT_LOOP_HZ

    def __post_init__(self) -> None:
        n = len(self.initial_positions_m)
        if len(self.autopilots) != n:
            raise FleetError(f"--autopilot lists {len(self.autopilots)} autopilots for {n} vehicles")
        if not 1 <= self.sysid_base and self.sysid_base + n - 1 <= 254:
            raise FleetError(f"system ids {self.sysid_base}..{self.sysid_base + n - 1} must lie in 1..254")
        if not 0 < self.base_port and self.base_port + n - 1 <= 65535:
            raise FleetError(f"ports {self.base_port}..{self.base_port + n - 1} must lie in 1..65535")
        if not (math.isfinite(self.speedup) and self.speedup > 0):
            raise FleetError(f"--speedup must be positive, got {self.speedup}")
        if self.physics_hz < self.loop_hz:
            raise FleetError(f"--physics-hz {self.physics_hz} must be at least the loop rate {self.loop_hz}")


class SitlFleet:
    """The vehicles, their physics and their MAVLink endpoints."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        pos = np.asarray(config.initial_positions_m, float).reshape(-1, 3)
        self.sim = QuadrotorFleet(hover_state(pos), physics_hz=config.physics_hz)
        n = self.sim.count
        self.dt_s = 1.0 / config.loop_hz
        self.autopilots = [make_autopilot(family, system_id=config.sysid_base + i, home_enu_m=pos[i])
                           for i, family in enumerate(config.autopilots)]
        for ap in self.autopilots:
            ap.set_tick(self.dt_s)
        self.endpoints: list[VehicleEndpoint] = []
        self.links: list[Link] = []
        self._states: list[PhysicalState] = []
        self._ref = Reference(pos_m=pos.copy())
        self.real_time_factor = 1.0
        self._gains_cache: list[tuple[float, ...]] = [()] * n
        self._refresh_states()

    @property
    def now_s(self) -> float:
        return self.sim.t_s

    async def open(self) -> None:
        """Bind every vehicle's UDP port (and TCP port if asked); FleetError names a busy one."""
        cfg = self.config
        for i, ap in enumerate(self.autopilots):
            url = f"udpin:{cfg.bind_host}:{cfg.base_port + i}"
            endpoint: VehicleEndpoint | None = None
            try:
                link = await open_link(url, source_system=ap.system_id,
                                       source_component=mavlink.MAV_COMP_ID_AUTOPILOT1,
                                       on_message=lambda msg, i=i: self.endpoints[i].on_message(msg),
                                       clock=time.monotonic, name=f"vehicle {ap.system_id}")
            except OSError as exc:
                await self.close()
                raise FleetError(f"cannot bind {url} for vehicle {ap.system_id}: {exc.strerror or exc}") from exc
            for out in cfg.outs:
                link.add_destination(*_host_port(out))
            self.links.append(link)
            endpoint = VehicleEndpoint(autopilot=ap, link=link, fleet_origin=cfg.origin,
                                       clock=lambda: self.sim.t_s, read_state=lambda i=i: self._states[i])
            endpoint.validate_param = self._param_validator(i)
            self.endpoints.append(endpoint)

    def _param_validator(self, index: int):
        def validate(name: str, value: float) -> None:
            if not name.startswith("BS_LAMBDA"):
                return
            ap = self.autopilots[index]
            lambdas = [ap.params[f"BS_LAMBDA{k}"] for k in range(1, 13)]
            lambdas[int(name.removeprefix("BS_LAMBDA")) - 1] = value
            gains = BacksteppingGains(lambdas=tuple(lambdas))
            minimum = MIN_STEPS_PER_FASTEST_TIME_CONSTANT * gains.fastest_pole_radps()
            if minimum > self.config.physics_hz:
                raise ParamRejected(f"{name}: needs physics at {minimum:.0f} Hz")
        return validate

    def _sync_gains(self, index: int) -> None:
        ap = self.autopilots[index]
        lambdas = tuple(ap.params[f"BS_LAMBDA{k}"] for k in range(1, 13)) + (ap.params[ap.tilt_param],)
        if lambdas == self._gains_cache[index]:
            return
        self._gains_cache[index] = lambdas
        tilt_rad = math.radians(lambdas[12] * (0.01 if ap.tilt_param == "ANGLE_MAX" else 1.0))
        self.sim.set_gains(index, BacksteppingGains(lambdas=lambdas[:12], tilt_limit_rad=tilt_rad))

    def _refresh_states(self) -> None:
        sim = self.sim
        thrust = sim.params.thrust_factor_ns2 * (sim.rotor_speeds_radps ** 2).sum(axis=1)
        on_ground = sim.on_ground
        self._states = [PhysicalState(pos_m=sim.state[i, 0:3].copy(), vel_mps=sim.state[i, 6:9].copy(),
                                      euler_rad=sim.state[i, 3:6].copy(), rates_radps=sim.state[i, 9:12].copy(),
                                      thrust_n=float(thrust[i]), on_ground=bool(on_ground[i]))
                        for i in range(sim.count)]

    def tick(self) -> None:
        """One loop period of sim time: autopilots, physics, telemetry."""
        now = self.sim.t_s
        ref = self._ref
        for i, ap in enumerate(self.autopilots):
            s = self._states[i]
            row, motors = ap.update(now, VehicleView(pos_m=s.pos_m, vel_mps=s.vel_mps, yaw_rad=float(s.euler_rad[2]),
                                                     on_ground=s.on_ground))
            self._sync_gains(i)
            ref.pos_m[i] = row.pos_m
            ref.vel_mps[i] = row.vel_mps
            ref.acc_mps2[i] = row.acc_mps2
            ref.track_pos[i] = row.track_pos
            ref.yaw_rad[i] = row.yaw_rad
            ref.yaw_rate_radps[i] = row.yaw_rate_radps
            ref.track_yaw[i] = row.track_yaw
            self.sim.motors_on[i] = motors
            if self.endpoints:
                self.endpoints[i].reference = row
        self.sim.reference = ref
        self.sim.advance(self.dt_s)
        self._refresh_states()
        now = self.sim.t_s
        for i, endpoint in enumerate(self.endpoints):
            endpoint.account_battery(now, self._states[i])
            endpoint.send_due(now, self._states[i])

    async def run(self, stop: asyncio.Event) -> None:
        """Tick until ``stop`` is set, pacing sim time to ``speedup`` × wall time."""
        loop = asyncio.get_running_loop()
        speedup = self.config.speedup
        wall0, sim0 = loop.time(), self.sim.t_s
        window_wall, window_sim = wall0, sim0
        while not stop.is_set():
            self.tick()
            wall_now = loop.time()
            delay = wall0 + (self.sim.t_s - sim0) / speedup - wall_now
            if delay < -1.0:
                # Far behind: re-anchor instead of bursting to catch up.
                wall0, sim0 = wall_now, self.sim.t_s
            if wall_now - window_wall >= RTF_WINDOW_S:
                self.real_time_factor = (self.sim.t_s - window_sim) / (wall_now - window_wall) / speedup
                if self.real_time_factor < RTF_REPORT_BELOW:
                    logger.warning("sitl-fleet is behind: real-time factor %.2f at --speedup %g",
                                   self.real_time_factor, speedup)
                window_wall, window_sim = wall_now, self.sim.t_s
            await asyncio.sleep(max(delay, 0.0))

    async def close(self) -> None:
        for link in self.links:
            await link.aclose()
        self.links.clear()


def _host_port(url: str) -> tuple[str, int]:
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in ("udp", "udpout") or not host or not port.isdigit():
        raise FleetError(f"--out {url!r}: expected udp:HOST:PORT")
    return host, int(port)
