"""One autopilot on one MAVLink link: bound to it, its telemetry, waits on its state, its setpoints.

A :class:`Vehicle` is bound to the autopilot the fleet assigns it (see :class:`gcs.flight.fleet.Fleet`
and :mod:`gcs.flight.roster`): one whose HEARTBEAT's ``autopilot`` is not MAV_AUTOPILOT_INVALID
and whose ``type`` is a vehicle, not a GCS, camera, gimbal or companion computer. From then on
it keeps the state of that (system id, component id) (:class:`gcs.flight.telemetry.VehicleTelemetry`)
and ignores everyone else.

Control. Once airborne under the ground station's setpoints a vehicle has a ``guard`` (set
by its adapter) checked on every HEARTBEAT; when it reports a problem (the pilot switched
modes, a failsafe, disarmed) the vehicle is *released*: no setpoint is sent to it again, so
the ground station never fights the pilot or the autopilot's own failsafe.

Frames. Telemetry is placed in the fleet frame (the paper's ENU) by
:mod:`gcs.flight.telemetry`; setpoints go the other way, into the vehicle's local NED frame
(:mod:`gcs.flight.setpoints`).

Time. Waits that are about the vehicle (a climb, a mode change seen in HEARTBEAT) are
measured on the vehicle's own clock (:mod:`gcs.flight.vehicle_clock`), so a simulated fleet
at any speed-up behaves the same. A wall-clock guard fails every wait when the vehicle has
been silent for ``silence_timeout_s``. The ground station's HEARTBEAT goes out once per
second of the vehicle's time, as its telemetry advances that clock
(:mod:`gcs.flight.ground_station`).

Signing. With a ``signing_key`` every link signs all it sends (MAVLink 2, link id = the
link's index, so each link is its own stream) and accepts only correctly signed, fresh
packets: HEARTBEAT included. A vehicle that has the key signs everything anyway, so an
unsigned heartbeat could only come from a vehicle without the key or from someone else on
the network; a forged one could bind a link to an impostor, or (its armed and mode bits)
release a vehicle mid-flight or hide a real failsafe from the guard. A vehicle without the
key, or with another one, is therefore never bound; :class:`NoHeartbeat` then says how
many of its packets were dropped and why. Without a key, a vehicle that signs is bound
(its packets read fine) with a warning that it will ignore our commands.
"""
from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable

from gcs.defaults import DEFAULT_RATE_HZ
from gcs.flight.ground_station import GCS_COMPONENT_ID, GCS_HEARTBEAT_INTERVAL_S
from gcs.flight.setpoints import SetpointSource, SetpointStream
from gcs.flight.telemetry import DECODERS, VehicleTelemetry
from protocol.defaults import GCS_SYSTEM_ID
from protocol.dialect import mavlink
from protocol.frames import GeoPoint
from protocol.link import Link, Message, PacketTap, open_link
from protocol.signing import SigningConfig

logger = logging.getLogger(__name__)

DEFAULT_SILENCE_TIMEOUT_S = 5.0
SILENCE_CHECK_PERIOD_S = 0.25  # how often waits look for a vehicle (or a fleet) gone silent, wall s

Condition = Callable[["Vehicle"], bool]
Problem = Callable[["Vehicle"], str | None]


class VehicleError(Exception):
    """A vehicle cannot be reached, refuses, or misbehaves; the message names it."""


class NoHeartbeat(VehicleError):
    """No autopilot heartbeat arrived on a link in time."""


class DuplicateSystemId(VehicleError):
    """Two links reach autopilots with the same system id."""


class VehicleTimeout(VehicleError):
    """A state the vehicle should reach (a mode, an altitude, disarmed) did not come in time."""


class TelemetryLost(VehicleError):
    """The vehicle went silent."""


class VehicleFailed(VehicleError):
    """The vehicle left the expected state while we waited (disarmed, changed mode)."""


class _Wait:
    """A pending :meth:`StateWaits.when`."""

    __slots__ = ("condition", "problem", "future", "deadline_s", "what", "timeout_s")

    def __init__(self, condition: Condition, problem: Problem | None, future: asyncio.Future[None],
                 deadline_s: float, what: str, timeout_s: float) -> None:
        self.condition = condition
        self.problem = problem
        self.future = future
        self.deadline_s = deadline_s
        self.what = what
        self.timeout_s = timeout_s


class StateWaits:
    """The pending waits on one vehicle's state (:meth:`when`), settled after each of its messages
    (:meth:`check`) and failed when it goes silent (:meth:`watch_silence`).

    Args:
        vehicle: whose state is waited on.
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.pending: list[_Wait] = []
        self._watching = False
        # The silence watch runs only while waits pend: a formation of a thousand vehicles waits on
        # none, and a thousand tasks waking four times a second would cost it a tenth of a core.
        self._watcher: asyncio.Task[None] | None = None

    def watch(self) -> None:
        """From now on fail the pending waits once the vehicle goes silent (:meth:`watch_silence`)."""
        self._watching = True
        self._watch_if_waiting()

    def stop_watching(self) -> None:
        """Stop the silence watch for good."""
        self._watching = False
        if self._watcher is not None:
            self._watcher.cancel()

    def _watch_if_waiting(self) -> None:
        if self._watching and self.pending and (self._watcher is None or self._watcher.done()):
            self._watcher = asyncio.get_running_loop().create_task(self.watch_silence())

    def when(self, condition: Condition, *, timeout_s: float, what: str,
             problem: Problem | None = None) -> asyncio.Future[None]:
        """A future that completes once ``condition(vehicle)`` holds; registered (and checked) now.

        Args:
            condition: the state to wait for.
            timeout_s: limit in vehicle time (wall time until the vehicle's clock is known);
                ``math.inf`` waits as long as the vehicle talks.
            what: names the state in the error, e.g. "mode OFFBOARD".
            problem: called on every update; a returned message fails the wait with
                :class:`VehicleFailed` (e.g. "disarmed").

        The future fails with :class:`VehicleTimeout`, :class:`VehicleFailed`, or
        :class:`TelemetryLost` when the vehicle is silent for its ``silence_timeout_s``.
        """
        loop = asyncio.get_running_loop()
        future: asyncio.Future[None] = loop.create_future()
        vehicle = self.vehicle
        if condition(vehicle):
            future.set_result(None)
            return future
        deadline = math.inf
        if math.isfinite(timeout_s):
            if vehicle.clock.time_s is not None:
                deadline = vehicle.clock.time_s + timeout_s
            else:
                timer = loop.call_later(timeout_s, self._expire, future, what, timeout_s, "s")
                future.add_done_callback(lambda _f: timer.cancel())
        wait = _Wait(condition, problem, future, deadline, what, timeout_s)
        self.pending.append(wait)
        self._watch_if_waiting()
        future.add_done_callback(lambda _f: self.pending.remove(wait) if wait in self.pending else None)
        return future

    def _expire(self, future: asyncio.Future[None], what: str, timeout_s: float, unit: str) -> None:
        if not future.done():
            vehicle = self.vehicle
            future.set_exception(VehicleTimeout(f"{vehicle.name}: {what} not reached within {timeout_s:g} {unit}"
                                                f"{vehicle.status_hint()}"))

    def check(self) -> None:
        """Settle the pending waits on the vehicle's state as it is now."""
        vehicle = self.vehicle
        now_s = vehicle.clock.time_s
        for wait in tuple(self.pending):
            future = wait.future
            if future.done():
                continue
            if wait.condition(vehicle):
                future.set_result(None)
                continue
            problem = wait.problem(vehicle) if wait.problem is not None else None
            if problem is not None:
                future.set_exception(VehicleFailed(f"{vehicle.name}: {problem} while waiting for {wait.what}"
                                                   f"{vehicle.status_hint()}"))
            elif now_s is not None and now_s >= wait.deadline_s:
                self._expire(future, wait.what, wait.timeout_s, "s of vehicle time")

    async def watch_silence(self) -> None:
        """Fail every pending wait once the vehicle, or its clock, has been silent for its
        ``silence_timeout_s`` of wall time, checked every :data:`SILENCE_CHECK_PERIOD_S`; runs while
        waits pend (:meth:`watch` and :meth:`when` start it)."""
        vehicle = self.vehicle
        while self.pending:
            await asyncio.sleep(SILENCE_CHECK_PERIOD_S)
            now = time.monotonic()
            if now - vehicle.last_heard_wall_s >= vehicle.silence_timeout_s:
                error = TelemetryLost(f"{vehicle.name}: no telemetry for {now - vehicle.last_heard_wall_s:.0f} s")
            elif now - vehicle.clock.advanced_wall_s >= vehicle.silence_timeout_s:
                error = TelemetryLost(f"{vehicle.name}: its clock stopped: no time-stamped telemetry for "
                                      f"{now - vehicle.clock.advanced_wall_s:.0f} s")
            else:
                continue
            for wait in tuple(self.pending):
                if not wait.future.done():
                    wait.future.set_exception(error)


async def open_gcs_link(url: str, *, on_message: Callable[[Message], None], packet_tap: PacketTap | None = None,
                        gcs_system_id: int = GCS_SYSTEM_ID, signing: SigningConfig | None = None) -> Link:
    """The ground station's link for ``url``: its ids ``gcs_system_id``/MAV_COMP_ID_MISSIONPLANNER, and
    every sender bound to the address or connection it was first heard on (``bind_sources``, see
    :mod:`protocol.link`), so that nobody else can speak for a vehicle; signed with ``signing`` if given."""
    return await open_link(url, source_system=gcs_system_id, source_component=GCS_COMPONENT_ID,
                           on_message=on_message, packet_tap=packet_tap, signing=signing, bind_sources=True)


class Vehicle(VehicleTelemetry):
    """One autopilot on one link: its telemetry (the base class), the waits on its state
    (:attr:`waits`), its guard, the ground station's HEARTBEAT to it and its setpoints (:attr:`setpoints`).

    Create it with :meth:`open`; :class:`gcs.flight.fleet.Fleet` does that and binds it to an autopilot.

    Args:
        url: the link's connection string (names the vehicle in errors until bound).
        fleet_origin: geodetic origin of the fleet frame.
        expected_system_id: bind only to this system id (None: the first autopilot heard).
        silence_timeout_s: wall seconds without a message after which waits fail.
    """

    def __init__(self, url: str, *, fleet_origin: GeoPoint, expected_system_id: int | None = None,
                 silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S) -> None:
        super().__init__(url, fleet_origin=fleet_origin)
        self.expected_system_id = expected_system_id
        self.silence_timeout_s = silence_timeout_s
        self.link: Link | None = None
        self.setpoints = SetpointStream(self, self.send)
        self.on_update: Callable[[Vehicle], None] | None = None  # called with self after every message
        self.guard: Problem | None = None
        self.released: str | None = None
        self.gcs_heartbeat: Message | None = None  # the ground station's, sent each second of vehicle time
        # On a link shared with other vehicles: called once the HEARTBEAT went out, to count it for all of them.
        self.on_gcs_heartbeat_sent: Callable[[], None] | None = None
        self._next_gcs_heartbeat_s = -math.inf
        self.waits = StateWaits(self)

    @classmethod
    async def open(cls, url: str, *, fleet_origin: GeoPoint, expected_system_id: int | None = None,
                   silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S,
                   packet_tap: PacketTap | None = None, gcs_system_id: int = GCS_SYSTEM_ID,
                   signing: SigningConfig | None = None) -> Vehicle:
        """A vehicle with its link open (GCS ids ``gcs_system_id``/MAV_COMP_ID_MISSIONPLANNER, signed
        with ``signing`` if given, each sender bound to its address: see :func:`open_gcs_link`), not yet bound."""
        vehicle = cls(url, fleet_origin=fleet_origin, expected_system_id=expected_system_id,
                      silence_timeout_s=silence_timeout_s)
        vehicle.link = await open_gcs_link(url, on_message=vehicle._on_message, packet_tap=packet_tap,
                                           gcs_system_id=gcs_system_id, signing=signing)
        return vehicle

    def __repr__(self) -> str:
        return f"<Vehicle {self.name}>"

    @property
    def setpoint_timeout_s(self) -> float | None:
        """The autopilot's setpoint-loss timeout, s (set by its adapter); setpoint gaps are warned of against it."""
        return self.setpoints.timeout_s

    @setpoint_timeout_s.setter
    def setpoint_timeout_s(self, timeout_s: float | None) -> None:
        self.setpoints.timeout_s = timeout_s

    def wall_timeout_s(self, vehicle_s: float) -> float:
        """Wall seconds in which ``vehicle_s`` of this vehicle's time pass, for timeouts the link counts
        in wall time (command ACKs); see :meth:`gcs.flight.vehicle_clock.VehicleClock.wall_timeout_s`."""
        return self.clock.wall_timeout_s(vehicle_s)

    def bind(self, heartbeat: Message) -> None:
        """Follow the autopilot that sent ``heartbeat`` from now on, and watch it for silence (which
        fails every pending wait, see :meth:`when`)."""
        self.system_id = heartbeat.get_srcSystem()
        self.component_id = heartbeat.get_srcComponent()
        self.autopilot = heartbeat.autopilot
        self.mav_type = heartbeat.type
        if (self.link is not None and self.link.mav.signing.secret_key is None
                and heartbeat.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED):
            logger.warning("%s signs its packets (MAVLink 2 signing) and will ignore our unsigned commands; "
                           "give the ground station its key (--signing-key)", self.name)
        self._on_heartbeat(heartbeat)
        self.waits.watch()

    def receive(self, msg: Message) -> None:
        """Take ``msg`` as if it had arrived on the link (a replayed log feeds a vehicle so)."""
        self._on_message(msg)

    def _on_message(self, msg: Message) -> None:
        kind = msg.get_type()
        if msg.get_srcSystem() != self.system_id:  # not bound yet, or another system's
            return
        self.rx_wall_s = time.monotonic()
        rejected = self.rejected_messages
        if kind == "STATUSTEXT":  # any component of the vehicle may explain a refusal
            self.decode_statustext(msg)
        elif msg.get_srcComponent() != self.component_id:
            self.last_heard_wall_s = self.rx_wall_s
            return
        handler = self._HANDLERS.get(kind)
        if handler is not None:
            handler(self, msg)
        self._took(rejected)

    def receive_local_position(self, component_id: int, time_boot_ms: int, pos_ned_m: tuple[float, float, float],
                               vel_ned_mps: tuple[float, float, float], rx_wall_s: float) -> None:
        """Take a LOCAL_POSITION_NED of this vehicle's system decoded in a batch
        (:mod:`gcs.flight.raw_telemetry`): its sender's component, vehicle time (ms), local NED position
        (m) and velocity (m/s), and when it arrived (``time.monotonic``); exactly as a decoded one."""
        self.rx_wall_s = rx_wall_s
        if component_id != self.component_id:
            self.last_heard_wall_s = rx_wall_s
            return
        rejected = self.rejected_messages
        self._stream_after(self.take_local_position(time_boot_ms, pos_ned_m, vel_ned_mps))
        self._took(rejected)

    def receive_attitude(self, component_id: int, time_boot_ms: int, roll_rad: float, pitch_rad: float,
                         rx_wall_s: float) -> None:
        """Take an ATTITUDE of this vehicle's system decoded in a batch, as :meth:`receive_local_position`."""
        self.rx_wall_s = rx_wall_s
        if component_id != self.component_id:
            self.last_heard_wall_s = rx_wall_s
            return
        rejected = self.rejected_messages
        self.take_attitude(time_boot_ms, roll_rad, pitch_rad)
        self._took(rejected)

    def _took(self, rejected: int) -> None:
        """After a message of the vehicle's autopilot was taken (``rejected``: the count of rejected
        messages before it): note it heard, send the GCS HEARTBEAT if due, settle the waits, tell ``on_update``."""
        if self.rejected_messages != rejected:
            return  # implausible: it proves nothing, not even that the vehicle is alive
        self.last_heard_wall_s = self.rx_wall_s
        t = self.clock.time_s
        if (self.gcs_heartbeat is not None and t is not None and self.link is not None  # a replay has no link
                and not 0.0 <= self._next_gcs_heartbeat_s - t <= GCS_HEARTBEAT_INTERVAL_S):
            # Due: one per second of its time (or its clock went back: the vehicle rebooted).
            self._send_gcs_heartbeat(t)
        if self.waits.pending:
            self.waits.check()
        if self.on_update is not None:
            self.on_update(self)

    def _on_heartbeat(self, msg: Message) -> None:
        if not self.decode_heartbeat(msg):
            return
        if self.guard is not None and self.released is None:
            problem = self.guard(self)
            if problem is not None:
                self.release(problem)

    def _on_local_position(self, msg: Message) -> None:
        self._stream_after(self.decode_local_position(msg))

    def _stream_after(self, t: float | None) -> None:
        """After a position report of vehicle time ``t`` (None: rejected), the streamed setpoint if one is due."""
        if t is not None and self.setpoints.source is not None and self.origin_enu_m is not None:
            self.setpoints.send_from_source_if_due(t, self.origin_enu_m)

    _HANDLERS: dict[str, Callable[[Vehicle, Message], object]] = {
        **DECODERS, "HEARTBEAT": _on_heartbeat, "LOCAL_POSITION_NED": _on_local_position,
    }

    def _send_gcs_heartbeat(self, vehicle_time_s: float) -> None:
        """Send the ground station's HEARTBEAT, the next one due a second of vehicle time after ``vehicle_time_s``."""
        assert self.gcs_heartbeat is not None
        self._next_gcs_heartbeat_s = vehicle_time_s + GCS_HEARTBEAT_INTERVAL_S
        self.send(self.gcs_heartbeat)
        if self.on_gcs_heartbeat_sent is not None:
            self.on_gcs_heartbeat_sent()

    def gcs_heartbeat_reached(self) -> None:
        """The ground station's HEARTBEAT just went out on this vehicle's link (for another vehicle on it):
        the next one this vehicle needs is due a second of its own time from now."""
        if self.clock.time_s is not None:
            self._next_gcs_heartbeat_s = self.clock.time_s + GCS_HEARTBEAT_INTERVAL_S

    def when(self, condition: Condition, *, timeout_s: float, what: str,
             problem: Problem | None = None) -> asyncio.Future[None]:
        """A future that completes once ``condition(self)`` holds; see :meth:`StateWaits.when`."""
        return self.waits.when(condition, timeout_s=timeout_s, what=what, problem=problem)

    def release(self, reason: str) -> None:
        """Stop sending setpoints to this vehicle for good (the pilot or a failsafe has it); logged."""
        self.released = reason
        self.setpoints.stream(None)
        logger.warning("%s: %s; no more setpoints to it, it is left to the pilot and its autopilot",
                       self.name, reason)

    def send(self, msg: Message) -> None:
        """Send ``msg`` on this vehicle's link."""
        assert self.link is not None
        self.link.send(msg)

    def stream_setpoints(self, source: SetpointSource | None, *, rate_hz: float = DEFAULT_RATE_HZ) -> None:
        """Send ``source(vehicle time)`` (fleet frame) every 1/rate_hz s of vehicle time, or stop (None).

        Sending is driven by the vehicle's own LOCAL_POSITION_NED, so it keeps pace with a
        sped-up simulation.
        """
        self.setpoints.stream(source, rate_hz=rate_hz)

    async def aclose(self) -> None:
        """Stop the silence watch and close the link."""
        self.waits.stop_watching()
        if self.link is not None:
            await self.link.aclose()
