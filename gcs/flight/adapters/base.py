"""What every autopilot adapter shares: the flight settings, the setpoint sources, the
command and wait steps, and :class:`AutopilotAdapter`, the sequence's skeleton.

Every step sends its command, waits for the COMMAND_ACK and then for the HEARTBEAT (or
telemetry) that shows the new state; waits are registered before the request goes out and
measured on the vehicle's clock. Commands are resent with ``confirmation`` incremented and
MAV_RESULT_IN_PROGRESS is waited through (:func:`protocol.commands.send_command`). A refused
command raises :class:`CommandRefused` with the MAV_RESULT and the STATUSTEXTs the vehicle
sent about it (ArduPilot's "PreArm: ..." reasons, PX4's "Arming denied ...").

AUTOPILOT_VERSION gives the firmware version and capabilities (a vehicle without
SET_POSITION_TARGET_LOCAL_NED is refused). Once the vehicle holds z_d under external
control the adapter *engages* it: from then on a HEARTBEAT showing it disarmed or out of
OFFBOARD / GUIDED (the pilot took over, a failsafe fired) releases it
(:meth:`gcs.flight.vehicle.Vehicle.release`): no more setpoints, no landing command; the
ground station leaves it to the pilot. Both families land with MAV_CMD_NAV_LAND and wait
for the vehicle to disarm.

The family's facts (modes, frames, timeouts) come from :mod:`protocol.px4` and
:mod:`protocol.ardupilot`, the same the SITL's personalities fly by.
"""
from __future__ import annotations

import abc
import asyncio
import logging
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from gcs.defaults import DEFAULT_COMMAND_RETRIES, DEFAULT_PX4_TAKEOFF, DEFAULT_RATE_HZ, PX4_TAKEOFF_METHODS
from gcs.flight.setpoints import SETPOINT_FRAME, SetpointSource
from gcs.flight.startup import ReadinessStep, pending_step, position_estimate, telemetry_arrived
from gcs.flight.vehicle import Condition, Problem, Vehicle, VehicleError, VehicleTimeout
from protocol import px4
from protocol.ardupilot import PREARM_PREFIX
from protocol.autopilot_family import AutopilotFamily
from protocol.commands import CommandError, CommandResult, CommandTimeout, request_message, result_name, send_command
from protocol.dialect import mavlink
from protocol.frames import geodetic_to_enu
from protocol.link import LinkError

logger = logging.getLogger(__name__)

DEFAULT_CLIMB_SPEED_MPS = px4.TAKEOFF_SPEED.default  # PX4's MPC_TKO_SPEED default
DEFAULT_ALTITUDE_TOLERANCE_M = 0.2
DEFAULT_VERTICAL_SPEED_TOLERANCE_MPS = 0.1
# How long to wait for each ACK, in vehicle time: at --speedup 10 a lost ACK must not cost 10 s
# of the vehicle's time (PX4 disarms 10 s after arming without a takeoff, COM_DISARM_PRFLT).
COMMAND_ACK_TIMEOUT_S = 1.0
MODE_CHANGE_TIMEOUT_S = 5.0  # vehicle time; HEARTBEAT comes at 1 Hz
ARM_TIMEOUT_S = 5.0
ARM_RETRY_S = 1.0  # vehicle time between two arming attempts while the vehicle refuses
STREAM_START_TIMEOUT_S = 5.0
ORIGIN_REQUEST_INTERVAL_S = 2.0  # wall time between GPS_GLOBAL_ORIGIN requests while waiting for it
TAKEOFF_MARGIN_S = 30.0
VERTICAL_SPEED_FLOOR_MPS = 0.3  # for climb and landing timeouts
LAND_MARGIN_S = 60.0
REFUSAL_TEXT_WAIT_S = 0.5  # wall time for the STATUSTEXT that explains a refusal


class CommandRefused(VehicleError):
    """The vehicle answered a command with something other than MAV_RESULT_ACCEPTED.

    Args:
        since: the vehicle's ``statustext_count`` when the command went out; the texts after
            it explain the refusal (None: the latest text).
    """

    def __init__(self, vehicle: Vehicle, what: str, result: CommandResult, since: int | None = None) -> None:
        super().__init__(f"{vehicle.name}: {what} refused: {result_name(result.result)}"
                         f"{vehicle.status_hint(since)}")
        self.result = result


class StartupTimeout(VehicleTimeout):
    """A vehicle was not ready to fly (or not armed) by the start-up limit."""


class UnsupportedAutopilot(VehicleError):
    """No adapter flies this vehicle (autopilot family or vehicle type)."""


@dataclass(frozen=True, kw_only=True)
class FlightSettings:
    """How the adapters fly a vehicle.

    Attributes:
        setpoint_rate_hz: rate of the setpoint stream, Hz of vehicle time.
        climb_speed_mps: speed of the PX4 climb ramp, m/s.
        altitude_tolerance_m: a vehicle is at z_d within this, m.
        vertical_speed_tolerance_mps: ... and moving vertically slower than this, m/s.
        px4_takeoff: "offboard" (climb in OFFBOARD) or "auto" (AUTO.TAKEOFF, then OFFBOARD).
        command_retries: resends of a command that got no ACK, each after 1 s of vehicle time.
    """

    setpoint_rate_hz: float = DEFAULT_RATE_HZ
    climb_speed_mps: float = DEFAULT_CLIMB_SPEED_MPS
    altitude_tolerance_m: float = DEFAULT_ALTITUDE_TOLERANCE_M
    vertical_speed_tolerance_mps: float = DEFAULT_VERTICAL_SPEED_TOLERANCE_MPS
    px4_takeoff: str = DEFAULT_PX4_TAKEOFF
    command_retries: int = DEFAULT_COMMAND_RETRIES

    def __post_init__(self) -> None:
        if not (isinstance(self.command_retries, int) and self.command_retries >= 0):
            raise ValueError(f"FlightSettings.command_retries must be a whole number >= 0, got "
                             f"{self.command_retries!r}")
        for name in ("setpoint_rate_hz", "climb_speed_mps", "altitude_tolerance_m", "vertical_speed_tolerance_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"FlightSettings.{name} must be a positive number, got {value!r}")
        if self.px4_takeoff not in PX4_TAKEOFF_METHODS:
            raise ValueError(f"FlightSettings.px4_takeoff must be one of {', '.join(PX4_TAKEOFF_METHODS)}, "
                             f"got {self.px4_takeoff!r}")

    @property
    def position_interval_s(self) -> float:
        """LOCAL_POSITION_NED interval asked for: one report per setpoint tick.

        A formation tick waits for the leader's report of its due time (:mod:`gcs.flight.run`); a
        vehicle that reports on the tick grid (``sitl-fleet`` does: its 40 Hz loop holds a
        20 Hz stream exactly) gives every tick a fresh state at half the traffic of a doubled
        rate, which is what lets one ground station feed hundreds of vehicles.
        """
        return 1.0 / self.setpoint_rate_hz


DEFAULT_SETTINGS = FlightSettings()


def hold_source(pos_m: np.ndarray) -> SetpointSource:
    """A setpoint source holding ``pos_m`` (fleet frame) at rest."""
    pos = np.array(pos_m, dtype=float)
    zero = np.zeros(3)
    return lambda _t_s: (pos, zero, zero)


def climb_source(start_m: np.ndarray, z_m: float, speed_mps: float, t0_s: float) -> SetpointSource:
    """A vertical ramp from ``start_m`` to altitude ``z_m`` at ``speed_mps``, from vehicle time ``t0_s``.

    Position and velocity are fed forward; after the ramp the source holds (x0, y0, z_m).
    """
    start = np.array(start_m, dtype=float)
    end = np.array([start[0], start[1], z_m])
    climb = z_m - start[2]
    duration_s = abs(climb) / speed_mps
    vel = np.array([0.0, 0.0, math.copysign(speed_mps, climb)])
    zero = np.zeros(3)

    def at(t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        elapsed = t_s - t0_s
        if elapsed >= duration_s:
            return end, zero, zero
        return start + vel * max(elapsed, 0.0), vel, zero

    return at


def forget_wait(future: asyncio.Future[Any]) -> None:
    """Drop a wait we no longer need, without an 'exception never retrieved' warning."""
    if not future.done():
        future.cancel()
    elif not future.cancelled():
        future.exception()


def problem_if_disarmed(vehicle: Vehicle) -> str | None:
    return None if vehicle.armed else "disarmed"


class AutopilotAdapter(abc.ABC):
    """The flight sequence of one autopilot family, for one vehicle.

    A subclass names its family's :attr:`facts`; the class attributes below are read from them.
    """

    facts: ClassVar[AutopilotFamily]
    autopilot: ClassVar[int]
    """The family's MAV_AUTOPILOT value."""
    family: ClassVar[str]
    """The family's name in logs and metrics ("PX4", "ArduPilot")."""
    external_mode: ClassVar[str]
    land_mode: ClassVar[str]
    local_frames: ClassVar[frozenset[int]]
    """Frames of SET_POSITION_TARGET_LOCAL_NED the family documents as accepted."""
    origin_from_home: ClassVar[bool]
    """Whether HOME_POSITION (minus its local offset) may stand in for GPS_GLOBAL_ORIGIN."""
    setpoint_timeout_s: ClassVar[float]
    """How long the family flies on without a setpoint before its failsafe, by default, s."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        facts = cls.facts
        cls.autopilot = facts.mav_autopilot
        cls.family = facts.label
        cls.external_mode = facts.external_mode
        cls.land_mode = facts.land_mode
        cls.local_frames = facts.local_frames
        cls.origin_from_home = facts.home_is_local_origin
        cls.setpoint_timeout_s = facts.setpoint_timeout.default

    def __init__(self, vehicle: Vehicle, settings: FlightSettings = DEFAULT_SETTINGS) -> None:
        if SETPOINT_FRAME not in self.local_frames:
            raise UnsupportedAutopilot(f"{vehicle.name}: {self.family} does not take setpoints in frame "
                                       f"{SETPOINT_FRAME}")
        self.vehicle = vehicle
        self.settings = settings
        self.firmware_version: tuple[int, int, int] | None = None
        self.startup_deadline_s = math.inf
        """Event-loop time by which the vehicle must be ready (:meth:`wait_preflight`) and armed; the run
        sets it from ``--heartbeat-timeout``. Infinite (an adapter used on its own): the readiness wait
        has no limit and a refused arming is final."""
        self.capabilities: int | None = None
        vehicle.origin_from_home = self.origin_from_home
        vehicle.setpoint_timeout_s = self.setpoint_timeout_s

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.vehicle.name}>"

    # ----- the family's mode table -----
    def custom_mode_of(self, name: str) -> int:
        """HEARTBEAT ``custom_mode`` of mode ``name``."""
        return self.facts.custom_mode(name)

    def mode_name(self, custom_mode: int) -> str:
        """Name of a HEARTBEAT ``custom_mode``."""
        return self.facts.mode_name(custom_mode)

    def set_mode_params(self, name: str) -> tuple[float, ...]:
        """MAV_CMD_DO_SET_MODE params for mode ``name``."""
        return self.facts.do_set_mode_params(name)

    @abc.abstractmethod
    def land_params(self) -> tuple[float, ...]:
        """MAV_CMD_NAV_LAND params that land where the vehicle is."""

    @property
    def mode(self) -> str:
        """The vehicle's current mode name."""
        return self.mode_name(self.vehicle.custom_mode)

    @property
    def in_external_mode(self) -> bool:
        """Whether the vehicle flies the ground station's setpoints (OFFBOARD / GUIDED)."""
        return self.vehicle.custom_mode == self.custom_mode_of(self.external_mode)

    # ----- the sequence -----
    async def prepare(self) -> None:
        """Identify the firmware, get telemetry streaming and the vehicle's local origin (its fleet position)."""
        await self.identify()
        await self.configure_streams()
        await self.wait_preflight()

    async def identify(self) -> None:
        """Read AUTOPILOT_VERSION: the firmware version and the MAVLink capabilities.

        Raises:
            UnsupportedAutopilot: the vehicle says it takes no SET_POSITION_TARGET_LOCAL_NED.
        """
        v = self.vehicle
        assert v.link is not None and v.system_id is not None and v.component_id is not None
        try:
            version = await request_message(v.link, target_system=v.system_id, target_component=v.component_id,
                                            message_id=mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                            retries=self.settings.command_retries)
        except CommandError as exc:
            logger.info("%s: no AUTOPILOT_VERSION (%s); assuming a current %s", v.name, exc, self.family)
            return
        sw = version.flight_sw_version
        self.firmware_version = (sw >> 24 & 0xFF, sw >> 16 & 0xFF, sw >> 8 & 0xFF)
        self.capabilities = version.capabilities
        logger.info("%s: %s %s", v.name, self.family, ".".join(map(str, self.firmware_version)))
        if not version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED:
            raise UnsupportedAutopilot(f"{v.name}: its AUTOPILOT_VERSION says it takes no "
                                       f"SET_POSITION_TARGET_LOCAL_NED; the formation needs it")

    @abc.abstractmethod
    async def configure_streams(self) -> None:
        """Make LOCAL_POSITION_NED, ATTITUDE, ... arrive at the rates the formation needs."""

    @property
    def readiness(self) -> tuple[ReadinessStep, ...]:
        """What the vehicle must have before it can fly, in the order it comes (:mod:`gcs.flight.startup`)."""
        return (ReadinessStep("telemetry", telemetry_arrived),
                ReadinessStep("local origin", lambda v: v.origin_enu_m is not None),
                ReadinessStep("position estimate", position_estimate))

    async def wait_preflight(self) -> None:
        """Wait until the vehicle has every step of :attr:`readiness`, asking for its origin meanwhile.

        No limit of its own: the run bounds the whole start-up (:mod:`gcs.flight.startup`); a
        vehicle that goes silent still fails the wait.
        """
        await self._fetch_origin(self.readiness)

    @abc.abstractmethod
    async def take_off(self, z_d_m: float) -> None:
        """Climb to fleet altitude ``z_d_m`` under external control; return holding there, engaged.

        On return a hold setpoint streams at ``settings.setpoint_rate_hz`` until the caller
        replaces it, and :meth:`engage` watches the vehicle.
        """

    def engage(self) -> None:
        """From now on, release the vehicle when it disarms or leaves its external mode."""
        self.vehicle.guard = self._flight_problem

    async def land(self) -> None:
        """MAV_CMD_NAV_LAND where the vehicle is, then wait until it has disarmed.

        A released vehicle is left alone: it is the pilot's (or its failsafe's).
        """
        v = self.vehicle
        v.guard = None
        if v.released is not None:
            logger.warning("%s: not landing it: %s", v.name, v.released)
            return
        if not v.armed:
            v.stream_setpoints(None)
            return
        if v.pos_m is not None:
            # Keep a setpoint stream alive until the landing mode has taken over (PX4 would
            # otherwise fail over on setpoint loss in between).
            v.stream_setpoints(hold_source(v.pos_m), rate_hz=self.settings.setpoint_rate_hz)
        landing = self.custom_mode_of(self.land_mode)
        await self.command_until("landing", mavlink.MAV_CMD_NAV_LAND, self.land_params(),
                                 lambda v: v.custom_mode == landing or not v.armed,
                                 what_state=f"mode {self.land_mode}",
                                 timeout_s=MODE_CHANGE_TIMEOUT_S)
        v.stream_setpoints(None)
        height_m = -v.local_position.pos_ned_m[2] if v.local_position is not None else 0.0
        timeout_s = max(height_m, 0.0) / VERTICAL_SPEED_FLOOR_MPS + LAND_MARGIN_S
        await v.when(lambda v: not v.armed, timeout_s=timeout_s, what="disarmed after landing")

    # ----- steps -----
    async def command(self, what: str, command: int, params: tuple[float, ...] = (), *,
                      allow: tuple[int, ...] = ()) -> CommandResult:
        """Send a command to the autopilot and return its final ACK.

        Results in ``allow`` are returned; any other refusal raises :class:`CommandRefused`
        (after a moment for the STATUSTEXT that explains it), no ACK :class:`VehicleTimeout`.
        """
        v = self.vehicle
        assert v.link is not None and v.system_id is not None and v.component_id is not None
        since = v.statustext_count
        explained = v.link.wait_for(lambda m: m.get_type() == "STATUSTEXT" and m.get_srcSystem() == v.system_id,
                                    REFUSAL_TEXT_WAIT_S)
        try:
            result = await send_command(v.link, target_system=v.system_id, target_component=v.component_id,
                                        command=command, params=params, retries=self.settings.command_retries,
                                        timeout_s=v.wall_timeout_s(COMMAND_ACK_TIMEOUT_S))
        except CommandTimeout as exc:
            forget_wait(explained)
            raise VehicleTimeout(f"{v.name}: {what}: {exc}") from None
        except BaseException:
            forget_wait(explained)
            raise
        if result.accepted or result.result in allow:
            forget_wait(explained)
            return result
        if v.statustext_count == since:
            try:
                await explained
            except LinkError:
                pass  # no explanation came
        else:
            forget_wait(explained)
        raise CommandRefused(v, what, result, since)

    async def command_until(self, what: str, command: int, params: tuple[float, ...], condition: Condition, *,
                            what_state: str, timeout_s: float) -> None:
        """:meth:`command`, then wait for the state it asks for.

        The wait is registered before the command goes out (a fast change is not missed); its
        limit, ``timeout_s`` of vehicle time, counts from the ACK, so resends after a lost
        packet (wall time) do not use it up on a sped-up simulation.
        """
        v = self.vehicle
        seen = v.when(condition, timeout_s=math.inf, what=what_state)
        try:
            await self.command(what, command, params)
            if not seen.done():
                await v.when(condition, timeout_s=timeout_s, what=what_state)
        finally:
            forget_wait(seen)

    async def set_mode(self, name: str) -> None:
        """MAV_CMD_DO_SET_MODE, then wait for the HEARTBEAT showing mode ``name``."""
        custom = self.custom_mode_of(name)
        await self.command_until(f"mode {name}", mavlink.MAV_CMD_DO_SET_MODE, self.set_mode_params(name),
                                 lambda v: v.custom_mode == custom, what_state=f"mode {name} in HEARTBEAT",
                                 timeout_s=MODE_CHANGE_TIMEOUT_S)

    async def arm(self) -> None:
        """Arm, then wait for the HEARTBEAT showing the vehicle armed.

        A refusal is retried every :data:`ARM_RETRY_S` of vehicle time until the start-up limit
        (:attr:`startup_deadline_s`): ArduCopter refuses for some 20 s after its EKF origin
        ("PreArm: Need Position Estimate"), PX4 while its estimator settles. Each new reason is logged.
        """
        loop = asyncio.get_running_loop()
        said: set[str] = set()
        while True:
            try:
                await self.command_until("arming", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), lambda v: v.armed,
                                         what_state="armed in HEARTBEAT", timeout_s=ARM_TIMEOUT_S)
                return
            except CommandRefused as exc:
                if not (loop.time() + self.vehicle.wall_timeout_s(ARM_RETRY_S) < self.startup_deadline_s < math.inf):
                    if not said:
                        raise
                    raise StartupTimeout(f"{exc} (retried until the start-up limit)") from None
                reason = str(exc)
                if reason not in said:
                    said.add(reason)
                    logger.info("%s; retrying every %g s", reason, ARM_RETRY_S)
            await self.wait_vehicle_time(ARM_RETRY_S)

    def _flight_problem(self, vehicle: Vehicle) -> str | None:
        if not vehicle.armed:
            return "disarmed"
        if not self.in_external_mode:
            return f"left {self.external_mode} (now {self.mode})"
        return None

    async def wait_altitude(self, z_d_m: float, timeout_s: float, problem: Problem | None = None) -> None:
        """Wait until the vehicle holds fleet altitude ``z_d_m``.

        ``problem`` fails the wait (default: disarmed or out of the external mode).
        """
        tol_m = self.settings.altitude_tolerance_m
        tol_mps = self.settings.vertical_speed_tolerance_mps

        def arrived(v: Vehicle) -> bool:
            return (v.pos_m is not None and v.vel_mps is not None and abs(v.pos_m[2] - z_d_m) <= tol_m
                    and abs(v.vel_mps[2]) <= tol_mps)

        await self.vehicle.when(arrived, timeout_s=timeout_s, what=f"altitude {z_d_m:g} m",
                                problem=problem or self._flight_problem)

    async def wait_vehicle_time(self, duration_s: float) -> None:
        """Let ``duration_s`` of the vehicle's own time pass."""
        v = self.vehicle
        assert v.time_s is not None
        until_s = v.time_s + duration_s
        await v.when(lambda v: v.time_s is not None and v.time_s >= until_s,
                     timeout_s=duration_s + STREAM_START_TIMEOUT_S, what=f"{duration_s:g} s of vehicle time")

    async def _fetch_origin(self, steps: tuple[ReadinessStep, ...]) -> None:
        """Ask for GPS_GLOBAL_ORIGIN and HOME_POSITION (again every ``ORIGIN_REQUEST_INTERVAL_S``)
        until the vehicle has every one of ``steps``; new "PreArm:" STATUSTEXTs are logged meanwhile.

        Raises:
            StartupTimeout: not there by :attr:`startup_deadline_s`.
        """
        v = self.vehicle
        assert v.link is not None and v.system_id is not None and v.component_id is not None
        loop = asyncio.get_running_loop()
        since = v.statustext_count
        shown = since
        placed = v.when(lambda v: pending_step(steps, v) is None, timeout_s=math.inf,
                        what=", ".join(step.name for step in steps))
        try:
            while not placed.done() and loop.time() < self.startup_deadline_s:
                for message_id in (mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, mavlink.MAVLINK_MSG_ID_HOME_POSITION):
                    try:
                        await request_message(v.link, target_system=v.system_id, target_component=v.component_id,
                                              message_id=message_id)
                    except CommandError as exc:
                        logger.info("%s: %s", v.name, exc)  # not there yet, or it comes with the stream
                    if placed.done():
                        break
                for text in self._prearm_texts(shown):
                    logger.warning("%s: %s", v.name, text)
                shown = v.statustext_count
                await asyncio.wait([placed], timeout=min(ORIGIN_REQUEST_INTERVAL_S,
                                                         max(self.startup_deadline_s - loop.time(), 0.0)))
            if not placed.done():
                step = pending_step(steps, v)
                texts = self._prearm_texts(since)
                raise StartupTimeout(f"{v.name}: no {step.name if step else 'readiness'} within the start-up "
                                     f"limit{v.status_hint()}"
                                     + (f"; pre-arm checks: {'; '.join(texts)}" if texts else ""))
            await placed
        finally:
            forget_wait(placed)

    def _prearm_texts(self, since: int) -> list[str]:
        """The distinct "PreArm:" STATUSTEXTs after the ``since``-th, oldest first."""
        v = self.vehicle
        recent = list(v.statustexts)[max(0, len(v.statustexts) - (v.statustext_count - since)):]
        return list(dict.fromkeys(t.text for t in recent if t.text.startswith(PREARM_PREFIX)))

    @property
    def home_altitude_m(self) -> float:
        """The vehicle's home altitude in the fleet frame (its current one if home is unknown), m."""
        v = self.vehicle
        if v.home is not None:
            return float(geodetic_to_enu(v.home.lat_deg, v.home.lon_deg, v.home.alt_m, v.fleet_origin)[2])
        assert v.pos_m is not None
        return float(v.pos_m[2])
