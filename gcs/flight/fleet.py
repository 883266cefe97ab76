"""The vehicles of one flight on their MAVLink links: connected, assigned, fed their setpoints together.

A :class:`Fleet` opens each link once, sends the ground station's HEARTBEAT on it (1 Hz,
MAV_TYPE_GCS, system id 255 unless told otherwise), hears the autopilots on every link and
assigns them to the scenario's vehicles (:mod:`gcs.flight.roster`): with one link per vehicle,
vehicle i is the first autopilot heard on link i; otherwise, once enough are heard across all
links (and heard a second longer, :data:`ASSIGN_SETTLE_S`), in ascending (network, system id),
or as ``vehicle_ids`` (``--vehicles``) says. Links
that carry one vehicle and links that carry many (``udpin:0.0.0.0:14550`` hearing a whole
``sitl-fleet --out``, ``udpout`` to a ``sitl-fleet --shared-port``, a router) mix freely.
Two autopilots with one (network, system id), or one using the GCS's own id, stop the start
naming both; those not needed are listed once and left alone (:meth:`Fleet.other_systems`),
as is one that appears after the start. Each (system id, component id) is bound to the
address it was first heard from (:mod:`protocol.link`), so another sender on the same link
cannot speak for it. Every message reaches its vehicle by one look-up
(:mod:`gcs.flight.link_router`); on a link shared by several vehicles one GCS HEARTBEAT
serves them all, and a tick's setpoints leave packed several to a datagram. With a
``signing_key`` link ``i`` signs with link id ``i mod 256``.

Codec (``codec``, :data:`gcs.defaults.CODECS`): with "batch" (unsigned links) every link's
LOCAL_POSITION_NED and ATTITUDE are decoded a pass of the event loop at a time
(:mod:`gcs.flight.raw_telemetry`) and a tick's setpoints for the whole fleet are packed in one
:func:`protocol.batch_codec.pack_frames` call; the vehicles take and the links carry the same
as with "pymavlink", one message at a time.
"""
from __future__ import annotations

import asyncio
import collections
import contextlib
import functools
import time
from dataclasses import replace
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from gcs.defaults import DEFAULT_CODEC, DEFAULT_HEARTBEAT_TIMEOUT_S, Codec
from gcs.flight.events import SetpointGapWarning
from gcs.flight.ground_station import GCS_HEARTBEAT_INTERVAL_S, gcs_heartbeat
from gcs.flight.setpoints import POSITION_ONLY_TYPE_MASK, SETPOINT_FRAME, setpoint_local_ned
from gcs.flight.link_router import LinkRouter, OtherSystem, describe_origin
from gcs.flight.raw_telemetry import RawTelemetry
from gcs.flight.roster import HeardAutopilot, Roster, VehicleId, duplicate, format_vehicle_id
from gcs.flight.vehicle import (DEFAULT_SILENCE_TIMEOUT_S, SILENCE_CHECK_PERIOD_S, DuplicateSystemId, NoHeartbeat,
                                TelemetryLost, Vehicle, VehicleError, open_gcs_link)
from protocol.batch_codec import pack_frames
from protocol.defaults import GCS_SYSTEM_ID
from protocol.dialect import mavlink
from protocol.frames import GeoPoint, ned_to_enu
from protocol.link import Link, Message, PacketTap, UdpLink
from protocol.signing import SigningConfig


_SETPOINT = mavlink.MAVLink_set_position_target_local_ned_message
# The columns of a packed setpoint row (fieldnames order), the message send_local_ned builds.
_SP = {name: _SETPOINT.fieldnames.index(name) for name in _SETPOINT.fieldnames}
_SP_POSITION = [_SP[name] for name in ("x", "y", "z")]
_SP_FEED_FORWARD = [_SP[name] for name in ("vx", "vy", "vz", "afx", "afy", "afz")]

# Once enough autopilots are heard on shared links, listen this much longer (wall time, an autopilot's
# heartbeat period) before assigning them: every autopilot there is heard, so the lowest system ids
# fly whatever order they came in, and two with one id are seen before either flies.
ASSIGN_SETTLE_S = 1.0


class Fleet:
    """The vehicles of one flight, in scenario order, on their links.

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
        self.routers: list[LinkRouter] = []  # one per link, in the order given
        self.roster = Roster(gcs_system_id=GCS_SYSTEM_ID)
        self.network_order: list[str] = [""]
        self._heartbeat_task: asyncio.Task[None] | None = None
        self._gcs_heartbeat = gcs_heartbeat()
        self._heard = asyncio.Event()  # a new autopilot was heard (while assigning)
        self._duplicate: DuplicateSystemId | None = None
        self._packed_links: list[UdpLink] = []  # links with several vehicles: a tick's setpoints leave packed
        self.raw: RawTelemetry | None = None  # codec "batch": the links' telemetry decoded in batches
        self._pack_setpoints = False  # codec "batch": a tick's setpoints packed in one batch
        for vehicle in vehicles:
            self.add(vehicle)

    def add(self, vehicle: Vehicle) -> None:
        """Make ``vehicle`` the fleet's last; its setpoint-gap warnings go to the fleet's from now on."""
        self.setpoint_gap_warnings += vehicle.setpoints.gap_warnings
        vehicle.setpoints.gap_warnings = self.setpoint_gap_warnings
        vehicle.gcs_heartbeat = self._gcs_heartbeat
        self.vehicles.append(vehicle)

    def __len__(self) -> int:
        return len(self.vehicles)

    def __iter__(self) -> Iterator[Vehicle]:
        return iter(self.vehicles)

    def __getitem__(self, index: int) -> Vehicle:
        return self.vehicles[index]

    @classmethod
    async def connect(cls, urls: Sequence[str], *, fleet_origin: GeoPoint, vehicle_count: int | None = None,
                      networks: Sequence[str] | None = None, vehicle_ids: Sequence[VehicleId] | None = None,
                      expected_system_ids: Sequence[int | None] | None = None,
                      heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S,
                      silence_timeout_s: float = DEFAULT_SILENCE_TIMEOUT_S,
                      packet_tap: PacketTap | None = None, gcs_system_id: int = GCS_SYSTEM_ID,
                      signing_key: bytes | None = None, codec: Codec = DEFAULT_CODEC) -> Fleet:
        """Open every link, announce the GCS (as ``gcs_system_id``), and assign the autopilots heard on
        them to the vehicles (:mod:`gcs.flight.roster`).

        ``urls``: the links (a URL given several times is one link); ``vehicle_count``: how many
        vehicles (default: ``len(vehicle_ids)``, else one per URL); ``networks``: the network of each
        URL (default: all one network ``""``); ``vehicle_ids``: exactly these (network, system id), in
        scenario order (``--vehicles``); ``expected_system_ids``: one per vehicle, the system id it must
        have (None: any). ``packet_tap`` sees every frame of every link (see :mod:`protocol.link`).
        ``signing_key`` (32 bytes) signs every link, link ``i`` with link id ``i mod 256``; ``codec`` as
        in the module docstring (signed links always take the pymavlink path).

        Raises:
            NoHeartbeat: too few (or not the named) autopilots answered within ``heartbeat_timeout_s``.
            DuplicateSystemId: two autopilots answer with one (network, system id), or one uses ``gcs_system_id``.
            ValueError: a bad connection string or layout; LinkOpenError: a link cannot be opened.
        """
        nets = list(networks) if networks is not None else [""] * len(urls)
        if len(nets) != len(urls):
            raise ValueError(f"{len(urls)} links but {len(nets)} networks")
        count = vehicle_count if vehicle_count is not None else (
            len(vehicle_ids) if vehicle_ids is not None else len(urls))
        if vehicle_ids is not None and len(vehicle_ids) != count:
            raise ValueError(f"{count} vehicles but --vehicles names {len(vehicle_ids)}")
        if expected_system_ids is not None and len(expected_system_ids) != count:
            raise ValueError(f"{count} vehicles but {len(expected_system_ids)} expected system ids")
        links = list(dict.fromkeys(zip(nets, urls)))
        clash = collections.Counter(url for _, url in links)
        if (url := next((u for u, n in clash.items() if n > 1), None)) is not None:
            raise ValueError(f"{url} is in two networks; a link belongs to one")
        # One link per vehicle: link i flies vehicle i (as before links were shared).
        per_link = vehicle_ids is None and len(links) == len(urls) == count
        fleet = cls([])
        fleet.roster = Roster(gcs_system_id=gcs_system_id)
        fleet.network_order = list(dict.fromkeys(nets))
        try:
            for i, (network, url) in enumerate(links):
                router = LinkRouter(url=url, network=network, index=i, on_autopilot=fleet._hear)
                signing = None if signing_key is None else SigningConfig(key=signing_key, link_id=i % 256)
                router.link = await open_gcs_link(url, on_message=router, packet_tap=packet_tap,
                                                  gcs_system_id=gcs_system_id, signing=signing)
                fleet.routers.append(router)
                if codec == "batch" and signing is None:
                    if fleet.raw is None:
                        fleet.raw = RawTelemetry()
                    fleet.raw.attach(router)
            fleet._pack_setpoints = codec == "batch" and signing_key is None
            if per_link:
                choose = functools.partial(fleet.roster.per_link, expected_system_ids or [None] * count)
            else:
                wanted = list(vehicle_ids) if vehicle_ids is not None else [
                    None if sysid is None else (nets[0], sysid) for sysid in expected_system_ids or [None] * count]
                choose = functools.partial(fleet.roster.pooled, count, networks=fleet.network_order, wanted=wanted)
            chosen = await fleet._assign(choose, heartbeat_timeout_s, per_link=per_link, count=count,
                                         expected=expected_system_ids, wanted=vehicle_ids)
            for heard in chosen:
                fleet._fly(heard, fleet_origin=fleet_origin, silence_timeout_s=silence_timeout_s)
            fleet._leave_the_others_alone(chosen)
        except BaseException:
            await fleet.aclose()
            raise
        return fleet

    def _hear(self, heard: HeardAutopilot) -> None:
        """A router heard an autopilot that is not a vehicle yet (while the fleet assigns them)."""
        if self._duplicate is not None:
            return
        try:
            if self.roster.hear(heard):
                self._heard.set()
        except DuplicateSystemId as exc:
            self._duplicate = exc
            self._heard.set()

    def _claimed_elsewhere(self) -> DuplicateSystemId | None:
        """An autopilot heard whose (system id, component id) another address of its link also sent."""
        for heard in self.roster.heard.values():
            link = self.routers[heard.link_index].link
            assert link is not None
            origin = link.foreign_sources.get((heard.system_id, heard.component_id))
            if origin is not None:
                return duplicate(heard, replace(heard, origin=describe_origin(origin)))
        return None

    async def _assign(self, choose: Callable[[], list[HeardAutopilot] | None], timeout_s: float, *, per_link: bool,
                      count: int, expected: Sequence[int | None] | None,
                      wanted: Sequence[VehicleId] | None) -> list[HeardAutopilot]:
        """Wait until ``choose()`` names the vehicles' autopilots, at most ``timeout_s``, sending the GCS
        HEARTBEAT meanwhile; NoHeartbeat past it, DuplicateSystemId as soon as two share an id."""
        self._heartbeat_task = asyncio.get_running_loop().create_task(self._send_heartbeats())
        loop = asyncio.get_running_loop()
        deadline_s = loop.time() + timeout_s
        settled_s: float | None = None  # shared links: when every autopilot on them has been heard once
        while True:
            error = self._duplicate or self._claimed_elsewhere()
            if error is not None:
                raise error
            chosen = choose()
            if chosen is not None and settled_s is None and not per_link:
                settled_s = min(loop.time() + ASSIGN_SETTLE_S, deadline_s)
            if chosen is not None and (per_link or loop.time() >= settled_s):
                return chosen
            wake_s = deadline_s if settled_s is None else settled_s
            remaining_s = wake_s - loop.time()
            if remaining_s <= 0 and chosen is None:
                raise NoHeartbeat(self._missing(per_link=per_link, count=count, expected=expected, wanted=wanted,
                                                timeout_s=timeout_s))
            self._heard.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(max(remaining_s, 0.0)):
                    await self._heard.wait()

    def _fly(self, heard: HeardAutopilot, *, fleet_origin: GeoPoint, silence_timeout_s: float) -> None:
        """Make the autopilot ``heard`` the fleet's next vehicle, bound to it on its link."""
        router = self.routers[heard.link_index]
        vehicle = Vehicle(router.url, fleet_origin=fleet_origin, expected_system_id=heard.system_id,
                          silence_timeout_s=silence_timeout_s)
        vehicle.network = heard.network
        vehicle.link = router.link
        router.vehicles[heard.system_id] = vehicle
        self.add(vehicle)
        vehicle.bind(heard.heartbeat)
        for shared in self.routers:
            if len(shared.vehicles) > 1:
                for member in shared.vehicles.values():
                    member.on_gcs_heartbeat_sent = shared.heartbeat_sent

    def _leave_the_others_alone(self, chosen: Sequence[HeardAutopilot]) -> None:
        """List every autopilot heard and not chosen once; from now on a new one is late."""
        flown = {heard.key for heard in chosen}
        for heard in self.roster.heard.values():
            if heard.key not in flown:
                self.routers[heard.link_index].add_other(heard, late=False)
        for router in self.routers:
            router.on_autopilot = None
            router.on_clash = self._clash
        self._packed_links = [r.link for r in self.routers if len(r.vehicles) > 1 and isinstance(r.link, UdpLink)]
        for link in self._packed_links:
            link.carry_fleet()  # a burst of every vehicle's replies at once must not overflow it
        if self.raw is not None:
            self.raw.packed_links = self._packed_links

    def _clash(self, heard: HeardAutopilot) -> None:
        """A second autopilot with a vehicle's id (another component) spoke after the assignment."""
        if self._duplicate is None:
            self._duplicate = duplicate(self.roster.heard[heard.key], heard)

    def check_unique(self) -> None:
        """Before the vehicles take off: DuplicateSystemId if, since the assignment, a second autopilot
        (another component) answered with a vehicle's system id. From now on such a one is ignored."""
        for router in self.routers:
            router.on_clash = None
        if self._duplicate is not None:
            raise self._duplicate

    def other_systems(self) -> list[OtherSystem]:
        """The autopilots heard that the formation does not fly (late ones included), by link and system id."""
        return [other for router in self.routers for _, other in sorted(router.others.items())]

    def watch_others(self, callback: Callable[[str, Message], None] | None) -> None:
        """Call ``callback(network, message)`` with every message of an other system from now on (None: stop);
        e.g. their GLOBAL_POSITION_INT, for obstacles."""
        for router in self.routers:
            router.on_other_message = callback

    def _missing(self, *, per_link: bool, count: int, expected: Sequence[int | None] | None,
                 wanted: Sequence[VehicleId] | None, timeout_s: float) -> str:
        """Why the autopilots the vehicles need were not all heard in time (one line)."""
        heard = self.roster.heard
        if per_link:
            lines = []
            for i, router in enumerate(self.routers):
                sysid = expected[i] if expected is not None else None
                on_link = sorted(key[1] for key, a in heard.items() if a.link_index == i)
                if any(sysid is None or s == sysid for s in on_link):
                    continue
                lines.append(_no_heartbeat(router, sysid, on_link, timeout_s))
            return "; ".join(lines)
        links = ", ".join(router.url for router in self.routers)
        names = ", ".join(format_vehicle_id(key) for key in heard)
        if wanted is not None:
            missing = ", ".join(format_vehicle_id(key) for key in wanted if key not in heard)
            text = (f"no heartbeat from system {missing} (--vehicles) on {links} within {timeout_s:g} s"
                    + (f" (heard system {names})" if names else ""))
        else:
            where = f"share {links}" if len(self.routers) == 1 else f"are needed on {links}"
            text = (f"{count} vehicles {where}, but {len(heard)} autopilots answered on "
                    f"{'it' if len(self.routers) == 1 else 'them'} within {timeout_s:g} s"
                    + (f" (system {names})" if names else ""))
        hints = [hint for router in self.routers if router.link is not None
                 and (hint := _signing_hint(router.link)) is not None]
        return "; ".join([text, *hints])

    async def _send_heartbeats(self) -> None:
        # 1 Hz of each vehicle's own clock (see gcs.flight.ground_station). Each vehicle sends its
        # own as its telemetry advances that clock (Vehicle._send_gcs_heartbeat, when due; on a shared
        # link one serves all); this task covers, at 1 Hz of wall time, a link whose vehicles are not
        # assigned yet, or one of whose vehicles has a clock not known yet or not advanced for a second
        # (silent, or not time-stamping): one HEARTBEAT per link reaches every vehicle on it.
        heartbeat = self._gcs_heartbeat
        while True:
            now = time.monotonic()
            groups: dict[int, tuple[Link | None, list[Vehicle]]] = {
                id(router.link): (router.link, []) for router in self.routers}
            for vehicle in self.vehicles:
                groups.setdefault(id(vehicle.link), (vehicle.link, []))[1].append(vehicle)
            for link, vehicles in groups.values():
                if link is not None and (not vehicles or any(
                        v.clock.time_s is None or now - v.clock.advanced_wall_s >= GCS_HEARTBEAT_INTERVAL_S
                        for v in vehicles)):
                    link.send(heartbeat)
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

    def take_telemetry(self) -> None:
        """Hand the vehicles every report received so far (codec "batch" decodes them a pass of the
        event loop at a time; call it before reading the fleet's state for a tick)."""
        if self.raw is not None:
            self.raw.flush()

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
        # One conversion for the fleet: this runs between the last position report of a tick and the
        # first setpoint that answers it.
        ned = setpoint_local_ned(pos_m, vel_mps, acc_mps2, origin)
        packed = self._packed_links
        for link in packed:
            link.cork()
        if self._pack_setpoints:
            self._send_packed(ned)
        else:
            for vehicle, rows in zip(self.vehicles, ned.tolist()):  # Python floats, what the messages take
                if vehicle.released is None:
                    vehicle.setpoints.send_local_ned(rows)
        for link in packed:  # a shared link's setpoints leave several to a datagram
            link.uncork()

    def _send_packed(self, ned: np.ndarray) -> None:
        """Every vehicle not released its setpoint rows of ``ned`` (N, 3, 3: position m, velocity m/s,
        acceleration m/s², each its local NED), packed in one batch: the frames, sequence numbers and
        counts that :meth:`gcs.flight.setpoints.SetpointStream.send_local_ned` gives one by one."""
        flying = [i for i, vehicle in enumerate(self.vehicles) if vehicle.released is None]
        if not flying:
            return
        vehicles = [self.vehicles[i] for i in flying]
        rows = np.zeros((len(flying), len(_SETPOINT.fieldnames)))
        # send_local_ned's int(round(ms)) & 0xFFFFFFFF: both round half to even.
        times_ms = np.rint(np.array([v.clock.time_s or 0.0 for v in vehicles]) * 1000.0)
        rows[:, _SP["time_boot_ms"]] = np.mod(times_ms, 2.0 ** 32)
        rows[:, _SP["target_system"]] = [v.system_id for v in vehicles]
        rows[:, _SP["target_component"]] = [v.component_id for v in vehicles]
        rows[:, _SP["coordinate_frame"]] = SETPOINT_FRAME
        masks = np.array([v.setpoints.type_mask for v in vehicles])
        rows[:, _SP["type_mask"]] = masks
        rows[:, _SP_POSITION + _SP_FEED_FORWARD] = ned[flying].reshape(len(flying), 9)
        rows[np.ix_(masks == POSITION_ONLY_TYPE_MASK, _SP_FEED_FORWARD)] = 0.0
        links = [v.link for v in vehicles]
        frames = pack_frames(_SETPOINT, [link.mav for link in links], rows)  # type: ignore[union-attr]
        for vehicle, link, frame in zip(vehicles, links, frames):
            link.send_bytes(frame)  # type: ignore[union-attr]
            vehicle.setpoints.note_sent()

    def drops(self) -> dict[str, dict[str, int]]:
        """What each link dropped, by its connection string: ``foreign`` frames claiming the ids of a
        sender bound to another address or connection (a udpout link's socket drops those in the
        kernel, uncounted), ``implausible`` messages of its vehicles that no vehicle can send."""
        return {router.url: {"foreign": router.link.stats.foreign_drops,
                             "implausible": sum(v.rejected_messages for v in router.vehicles.values())}
                for router in self.routers if router.vehicles and router.link is not None}

    def index_of(self, system_id: int, network: str | None = None) -> int:
        """Position in the fleet of the vehicle with ``system_id`` (in ``network``; None: the first network
        that has one); VehicleError if there is none."""
        for i, vehicle in enumerate(self.vehicles):
            if vehicle.system_id == system_id and network in (None, vehicle.network):
                return i
        named = f"network {network}, system id {system_id}" if network else f"system id {system_id}"
        raise VehicleError(f"no vehicle has {named}; the fleet has "
                           f"{', '.join(format_vehicle_id((v.network, v.system_id or 0)) for v in self.vehicles)}")

    async def aclose(self) -> None:
        """Stop the GCS heartbeat and close every link."""
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
        for vehicle in self.vehicles:
            await vehicle.aclose()
        for router in self.routers:
            if router.link is not None:
                await router.link.aclose()

    async def __aenter__(self) -> Fleet:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()


def _no_heartbeat(router: LinkRouter, sysid: int | None, heard: Sequence[int], timeout_s: float) -> str:
    """Why link ``router`` has no vehicle: no autopilot (with ``sysid``) among those ``heard`` on it."""
    if sysid is not None and heard:
        message = (f"no heartbeat from autopilot system {sysid} on {router.url} after {timeout_s:g} s "
                   f"(heard system {', '.join(map(str, heard))} instead)")
    elif router.heard_non_autopilots:
        others = ", ".join(f"{_type_name(mav_type)} (system {system}, component {component})"
                           for (system, component), mav_type in sorted(router.heard_non_autopilots.items()))
        message = f"no autopilot on {router.url}: only heard {others} within {timeout_s:g} s"
    else:
        message = f"no autopilot heartbeat on {router.url} after {timeout_s:g} s"
    hint = _signing_hint(router.link) if router.link is not None else None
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


def _type_name(mav_type: int) -> str:
    entry = mavlink.enums["MAV_TYPE"].get(mav_type)
    return entry.name if entry is not None else f"MAV_TYPE({mav_type})"
