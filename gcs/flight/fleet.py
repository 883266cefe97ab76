"""The vehicles of one flight, one MAVLink link each: connected, bound, fed their setpoints together.

A :class:`Fleet` opens one link per vehicle, sends the ground station's HEARTBEAT on each
(1 Hz, MAV_TYPE_GCS, system id 255 unless told otherwise), and binds each link to the first
autopilot that answers on it (see :mod:`gcs.flight.vehicle`). Two links reaching one system
id, or an autopilot using the GCS's own id, are refused. With a ``signing_key`` link ``i``
signs with link id ``i mod 256``.

Shared links. A connection string given for several vehicles opens one link for all of them
(``udpin:0.0.0.0:14550`` hearing a whole ``sitl-fleet --out udp:127.0.0.1:14550``, or a
router): its vehicles bind to distinct autopilots heard on it, those with an expected system
id to theirs, the others to the first others heard, in order of system id (all of them, when
the link reaches as many autopilots as it has vehicles). Each (system id, component id) is
bound to the address it was first heard from (:mod:`protocol.link`), so another sender on the
same link cannot speak for it.
"""
from __future__ import annotations

import asyncio
import collections
import functools
import time
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from gcs.defaults import DEFAULT_HEARTBEAT_TIMEOUT_S
from gcs.flight.events import SetpointGapWarning
from gcs.flight.ground_station import GCS_HEARTBEAT_INTERVAL_S, gcs_heartbeat
from gcs.flight.setpoints import setpoint_local_ned
from gcs.flight.telemetry import is_autopilot_heartbeat
from gcs.flight.vehicle import (DEFAULT_SILENCE_TIMEOUT_S, SILENCE_CHECK_PERIOD_S, DuplicateSystemId, NoHeartbeat,
                                TelemetryLost, Vehicle, VehicleError, open_gcs_link)
from protocol.defaults import GCS_SYSTEM_ID
from protocol.dialect import mavlink
from protocol.frames import GeoPoint, ned_to_enu
from protocol.link import Link, LinkTimeout, Message, PacketTap
from protocol.signing import SigningConfig


class Fleet:
    """The vehicles of one flight, one link each, in scenario order.

    Use :meth:`connect`, as an async context manager::

        async with await Fleet.connect(urls, fleet_origin=origin) as fleet:
            ...

    Attributes:
        vehicles: in scenario order.
        setpoint_gap_warnings: every vehicle's :class:`SetpointGapWarning`, in the order they came.
    """

    def __init__(self, vehicles: Sequence[Vehicle]) -> None:
        self.vehicles: list[Vehicle] = []
        self.setpoint_gap_warnings: list[SetpointGapWarning] = []
        self._heartbeat_task: asyncio.Task[None] | None = None
        for vehicle in vehicles:
            self.add(vehicle)

    def add(self, vehicle: Vehicle) -> None:
        """Make ``vehicle`` the fleet's last; its setpoint-gap warnings go to the fleet's from now on."""
        self.setpoint_gap_warnings += vehicle.setpoints.gap_warnings
        vehicle.setpoints.gap_warnings = self.setpoint_gap_warnings
        self.vehicles.append(vehicle)

    def __len__(self) -> int:
        return len(self.vehicles)

    def __iter__(self) -> Iterator[Vehicle]:
        return iter(self.vehicles)

    def __getitem__(self, index: int) -> Vehicle:
        return self.vehicles[index]

    @classmethod
    async def connect(cls, urls: Sequence[str], *, fleet_origin: GeoPoint,
                      expected_system_ids: Sequence[int | None] | None = None,
                      heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S,
                      silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S,
                      packet_tap: PacketTap | None = None, gcs_system_id: int = GCS_SYSTEM_ID,
                      signing_key: bytes | None = None) -> Fleet:
        """Open every link, announce the GCS (as ``gcs_system_id``), and bind each link to its autopilot.

        ``packet_tap`` sees every frame of every link (see :mod:`protocol.link`). ``signing_key``
        (32 bytes) signs every link, link ``i`` with link id ``i mod 256`` (see the module docstring).

        Raises:
            NoHeartbeat: a link heard no (matching) autopilot within ``heartbeat_timeout_s``.
            DuplicateSystemId: two links reach the same system id, or an autopilot uses ``gcs_system_id``.
            ValueError: a bad connection string; LinkOpenError: a link cannot be opened.
        """
        expected = list(expected_system_ids) if expected_system_ids is not None else [None] * len(urls)
        if len(expected) != len(urls):
            raise ValueError(f"{len(urls)} links but {len(expected)} expected system ids")
        fleet = cls([])
        uses = collections.Counter(urls)
        shared: dict[str, list[Vehicle]] = {}  # URL -> the vehicles on its one link
        try:
            for i, (url, sysid) in enumerate(zip(urls, expected)):
                signing = None if signing_key is None else SigningConfig(key=signing_key, link_id=i % 256)
                if uses[url] == 1:
                    fleet.add(await Vehicle.open(url, fleet_origin=fleet_origin, expected_system_id=sysid,
                                                  silence_timeout_s=silence_timeout_s, packet_tap=packet_tap,
                                                  gcs_system_id=gcs_system_id, signing=signing))
                    continue
                vehicle = Vehicle(url, fleet_origin=fleet_origin, expected_system_id=sysid,
                                  silence_timeout_s=silence_timeout_s)
                if url not in shared:
                    group = shared[url] = []
                    vehicle.link = await open_gcs_link(url, on_message=functools.partial(_deliver, group),
                                                       packet_tap=packet_tap, gcs_system_id=gcs_system_id,
                                                       signing=signing)
                else:
                    group = shared[url]
                    vehicle.link = group[0].link
                group.append(vehicle)
                fleet.add(vehicle)
            await fleet._bind_all(heartbeat_timeout_s)
        except BaseException:
            await fleet.aclose()
            raise
        return fleet

    async def _bind_all(self, timeout_s: float) -> None:
        groups: dict[int, list[Vehicle]] = {}  # id(link) -> its vehicles, in fleet order
        for vehicle in self.vehicles:
            groups.setdefault(id(vehicle.link), []).append(vehicle)
        self._heartbeat_task = asyncio.get_running_loop().create_task(self._send_heartbeats())
        results = await asyncio.gather(*(_autopilots_for(group, timeout_s) for group in groups.values()),
                                       return_exceptions=True)
        missing = []
        heartbeats: dict[Vehicle, Message] = {}
        for group, result in zip(groups.values(), results):
            if isinstance(result, LinkTimeout):
                missing.append(_no_heartbeat(group[0], timeout_s) if len(group) == 1
                               else _too_few_autopilots(group, timeout_s))
            elif isinstance(result, BaseException):
                raise result
            else:
                heartbeats.update(zip(group, result))
        if missing:
            raise NoHeartbeat("; ".join(missing))
        seen: dict[int, Vehicle] = {}
        for vehicle in self.vehicles:
            heartbeat = heartbeats[vehicle]
            sysid = heartbeat.get_srcSystem()
            assert vehicle.link is not None
            if sysid == vehicle.link.source_system:
                raise DuplicateSystemId(f"the autopilot on {vehicle.url} has system id {sysid}, the ground "
                                        f"station's own; give the GCS another one (--gcs-sysid)")
            if sysid in seen:
                raise DuplicateSystemId(f"system id {sysid} answers on both {seen[sysid].url} and {vehicle.url}; "
                                        f"give every vehicle its own system id")
            seen[sysid] = vehicle
            vehicle.bind(heartbeat)

    async def _send_heartbeats(self) -> None:
        # 1 Hz of each vehicle's own clock (see gcs.flight.ground_station). Each vehicle sends its
        # own as its telemetry advances that clock (Vehicle._send_gcs_heartbeat, when due); this task
        # covers, at 1 Hz of wall time, a vehicle whose clock is not known yet or has not advanced
        # for a second (silent, or not time-stamping).
        heartbeat = gcs_heartbeat()
        for vehicle in self.vehicles:
            vehicle.gcs_heartbeat = heartbeat
        while True:
            now = time.monotonic()
            for vehicle in self.vehicles:
                if vehicle.clock.time_s is None or now - vehicle.clock.advanced_wall_s >= GCS_HEARTBEAT_INTERVAL_S:
                    vehicle.send(heartbeat)
            await asyncio.sleep(GCS_HEARTBEAT_INTERVAL_S)

    async def when(self, condition: Callable[[Vehicle | None], bool], *, what: str,
                   give_up_at: Callable[[], float | None] | None = None) -> None:
        """Wait until ``condition(vehicle)`` holds, checked (first with None) and then after every
        message of any vehicle, with the vehicle that sent it. ``give_up_at`` is asked after each
        check that fails, until it names a time on the event loop's clock: the wait ends then,
        whether the condition holds or not.

        Raises:
            TelemetryLost: no vehicle at all sent anything for ``silence_timeout_s`` wall seconds.
        """
        if condition(None):
            return
        loop = asyncio.get_running_loop()
        future: asyncio.Future[None] = loop.create_future()
        timer: asyncio.TimerHandle | None = None

        def end() -> None:
            if not future.done():
                future.set_result(None)

        def arm_timer() -> None:
            nonlocal timer
            if timer is None and give_up_at is not None and (at := give_up_at()) is not None:
                timer = loop.call_at(at, end)

        def check(vehicle: Vehicle) -> None:
            if future.done():
                return
            if condition(vehicle):
                future.set_result(None)
            else:
                arm_timer()

        arm_timer()
        for vehicle in self.vehicles:
            vehicle.on_update = check
        silence_s = min(v.silence_timeout_s for v in self.vehicles)
        try:
            # asyncio.wait, not wait_for: Python 3.11's wait_for drops a cancellation (SIGINT's) that
            # arrives in the loop pass the future completes in, and this wait runs every tick.
            while not (await asyncio.wait((future,), timeout=SILENCE_CHECK_PERIOD_S))[0]:
                quiet_s = time.monotonic() - max(v.last_heard_wall_s for v in self.vehicles)
                if quiet_s >= silence_s:
                    raise TelemetryLost(f"no telemetry from any vehicle for {quiet_s:.0f} s while waiting "
                                        f"for {what}")
        finally:
            for vehicle in self.vehicles:
                vehicle.on_update = None
            future.cancel()
            if timer is not None:
                timer.cancel()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Latest measured positions and velocities (N, 3), fleet frame, m and m/s."""
        rows = []
        for vehicle in self.vehicles:
            position = vehicle.local_position
            if position is None or vehicle.origin_enu_m is None:
                raise VehicleError(f"{vehicle.name}: no position in the fleet frame yet")
            rows += (position.pos_ned_m, position.vel_ned_mps, vehicle.origin_enu_m)
        # One array of every vehicle's (position, velocity, origin) rows: three numpy calls, not three per vehicle.
        ned_pos, ned_vel, origin = np.array(rows).reshape(-1, 3, 3).transpose(1, 0, 2)
        return origin + ned_to_enu(ned_pos), ned_to_enu(ned_vel)

    def send_setpoints(self, pos_m: np.ndarray, vel_mps: np.ndarray, acc_mps2: np.ndarray) -> None:
        """Send every vehicle its row of the fleet-frame setpoints (N, 3 each), in its own local frame.

        Released vehicles get nothing.
        """
        origin = np.array([vehicle.origin_enu_m for vehicle in self.vehicles], dtype=float)
        # One conversion for the fleet, to Python floats (what the messages take): this runs between
        # the last position report of a tick and the first setpoint that answers it.
        ned = setpoint_local_ned(pos_m, vel_mps, acc_mps2, origin).tolist()
        for vehicle, rows in zip(self.vehicles, ned):
            if vehicle.released is None:
                vehicle.setpoints.send_local_ned(rows)

    def drops(self) -> dict[str, dict[str, int]]:
        """What each link dropped, by its connection string: ``foreign`` frames claiming the ids of a
        sender bound to another address or connection (a udpout link's socket drops those in the
        kernel, uncounted), ``implausible`` messages of its vehicles that no vehicle can send."""
        counts: dict[str, dict[str, int]] = {}
        for vehicle in self.vehicles:
            assert vehicle.link is not None
            entry = counts.setdefault(vehicle.url, {"foreign": vehicle.link.stats.foreign_drops, "implausible": 0})
            entry["implausible"] += vehicle.rejected_messages
        return counts

    def index_of(self, system_id: int) -> int:
        """Position in the fleet of the vehicle with ``system_id``; VehicleError if there is none."""
        for i, vehicle in enumerate(self.vehicles):
            if vehicle.system_id == system_id:
                return i
        raise VehicleError(f"no vehicle has system id {system_id}; the fleet has "
                           f"{', '.join(str(v.system_id) for v in self.vehicles)}")

    async def aclose(self) -> None:
        """Stop the GCS heartbeat and close every link."""
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
        for vehicle in self.vehicles:
            await vehicle.aclose()

    async def __aenter__(self) -> Fleet:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()


def _deliver(vehicles: list[Vehicle], msg: Message) -> None:
    """A shared link's ``on_message``: every vehicle on it takes what is its own."""
    for vehicle in vehicles:
        vehicle.receive(msg)


async def _autopilots_for(vehicles: list[Vehicle], timeout_s: float) -> list[Message]:
    """The HEARTBEAT each of ``vehicles`` (all on one link) binds to; LinkTimeout if too few autopilots
    answer within ``timeout_s``. One vehicle takes the first that it accepts; several take distinct
    ones, those with an expected system id theirs, the others those heard first, in order of system id."""
    link = vehicles[0].link
    assert link is not None
    if len(vehicles) == 1:
        return [await link.wait_for(vehicles[0].accepts_heartbeat, timeout_s)]
    heard: dict[int, Message] = {}
    loop = asyncio.get_running_loop()
    deadline_s = loop.time() + timeout_s
    with link.subscribe(is_autopilot_heartbeat) as heartbeats:
        while (chosen := _assign(vehicles, heard)) is None:
            heartbeat = await heartbeats.get(timeout_s=max(deadline_s - loop.time(), 0.0))
            heard.setdefault(heartbeat.get_srcSystem(), heartbeat)
    return chosen


def _assign(vehicles: list[Vehicle], heard: dict[int, Message]) -> list[Message] | None:
    """Distinct heartbeats of ``heard`` (by system id) for ``vehicles``, or None while there are too few."""
    wanted = {v.expected_system_id for v in vehicles} - {None}
    if not wanted <= heard.keys():
        return None
    free = iter(sorted(heard.keys() - wanted))
    chosen = []
    for vehicle in vehicles:
        sysid = vehicle.expected_system_id if vehicle.expected_system_id is not None else next(free, None)
        if sysid is None:
            return None
        chosen.append(heard[sysid])
    return chosen


def _too_few_autopilots(vehicles: list[Vehicle], timeout_s: float) -> str:
    heard = sorted(vehicles[0].heard_system_ids)
    text = (f"{len(vehicles)} vehicles share {vehicles[0].url}, but {len(heard)} autopilots answered on it within "
            f"{timeout_s:g} s" + (f" (system {', '.join(map(str, heard))})" if heard else ""))
    hint = _signing_hint(vehicles[0].link) if vehicles[0].link is not None else None
    return text if hint is None else f"{text}; {hint}"


def _no_heartbeat(vehicle: Vehicle, timeout_s: float) -> str:
    message = _missing_autopilot(vehicle, timeout_s)
    hint = _signing_hint(vehicle.link) if vehicle.link is not None else None
    return message if hint is None else f"{message}; {hint}"


def _signing_hint(link: Link) -> str | None:
    """Why a signed link heard nothing: its packets dropped for their signature, if any were."""
    if not link.stats.signing_rejects:
        return None
    signing = link.mav.signing
    # Nothing is accepted unsigned on a GCS link, so every bad signature is also a reject.
    badly_signed = signing.badsig_count
    unsigned = max(0, signing.reject_count - badly_signed)
    if not unsigned:
        return f"dropped {badly_signed} packets signed with another key: is --signing-key the vehicle's?"
    if not badly_signed:
        return f"dropped {unsigned} unsigned packets: does the vehicle sign (sitl-fleet --signing-key)?"
    return f"dropped {badly_signed} packets signed with another key and {unsigned} unsigned: check --signing-key"


def _missing_autopilot(vehicle: Vehicle, timeout_s: float) -> str:
    others = sorted(vehicle.heard_system_ids - {vehicle.expected_system_id})
    if vehicle.expected_system_id is not None and others:
        return (f"no heartbeat from autopilot system {vehicle.expected_system_id} on {vehicle.url} after "
                f"{timeout_s:g} s (heard system {', '.join(map(str, others))} instead)")
    if vehicle.heard_others:
        heard = ", ".join(f"{_type_name(mav_type)} (system {system}, component {component})"
                          for (system, component), mav_type in sorted(vehicle.heard_others.items()))
        return f"no autopilot on {vehicle.url}: only heard {heard} within {timeout_s:g} s"
    return f"no autopilot heartbeat on {vehicle.url} after {timeout_s:g} s"


def _type_name(mav_type: int) -> str:
    entry = mavlink.enums["MAV_TYPE"].get(mav_type)
    return entry.name if entry is not None else f"MAV_TYPE({mav_type})"
