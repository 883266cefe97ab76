"""The SITL fleet: one process, N vehicles, one event loop, sim time paced to wall time.

Every tick (``loop_hz`` of sim time) each autopilot updates on the vehicles' state, the
fleet physics advances one tick in one compiled call, and every endpoint sends what is due.
Packets are handled between ticks as they arrive. Sim time runs ``speedup`` times wall time;
if the machine cannot keep up, sim time slows down (it never skips) and the real-time factor
is reported. With ``lockstep`` sim time instead runs as fast as the CPU allows (``speedup``
then only bounds it) but never further ahead of the ground station than its setpoints allow
(:mod:`sitl_sim.lockstep`). :meth:`SitlFleet.summary` gives the run in one line: real-time
factor, packets sent, and the setpoint rate each vehicle received on its own clock. Streams
run on whole ticks, so no message comes faster than the loop rate.

Speed: the tick is per-vehicle Python only where the state machines need it (the autopilots
at the loop rate, 40 Hz); the physics of the whole fleet is one compiled call, and the
telemetry of all vehicles is converted once per tick from the fleet's arrays
(:class:`sitl_sim.telemetry.FleetTelemetry`). An airborne vehicle flying its ground station's
setpoints takes the autopilot's quick tick (:meth:`sitl_sim.autopilot.Autopilot.update`), and a
send phase calls only the vehicles with something due (each one's earliest stream due time in
one fleet array).

Ports: vehicle i listens on UDP ``base_port + i`` (and TCP ``tcp_base_port + i``); with
``shared_port`` every vehicle of network k is served on the one UDP port ``shared_port + k``
instead, as a router serves a fleet (:mod:`sitl_sim.shared_port`), each tick's frames packed
several to a datagram. A fleet larger than one network's system ids (254 - ``sysid_base`` + 1)
is several networks of equal size, each with system ids from ``sysid_base``:
``--count 1000`` is four networks of 250 (:attr:`FleetConfig.network_count`).

Codec (``codec``, ``sitl-fleet --codec``): ``batch`` (the default) packs each tick's
LOCAL_POSITION_NED and ATTITUDE for every vehicle due in one call per message
(:mod:`sitl_sim.frame_batch`, the same bytes in the same order) and reads the
SET_POSITION_TARGET_LOCAL_NED of a datagram in one call (:mod:`sitl_sim.setpoint_batch`);
``pymavlink`` packs and decodes message by message, as before. A signing fleet always goes
message by message.

Signing: with ``signing_key`` every vehicle signs all it sends (MAVLink 2, link id 0) and
accepts unsigned only :data:`protocol.signing.READ_ONLY_MESSAGES`, so a ground station
without the key still sees the vehicles and reads their parameters but cannot command them.
Unsigned, wrongly signed and replayed packets are dropped and counted per link
(``stats.signing_rejects``); a vehicle's UDP and TCP links share one replay window.
"""
from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from protocol.defaults import DEFAULT_BASE_PORT, DEFAULT_HOST, DEFAULT_SYSID_BASE
from protocol.frames import GeoPoint
from protocol.impairment import ImpairmentConfig
from protocol.link import Link, LinkOpenError, UdpLink, open_link
from protocol.dialect import mavlink
from protocol.signing import KEY_BYTES, READ_ONLY_MESSAGES, SigningConfig, share_replay_window
from sitl_sim.autopilot import Autopilot, Behaviour, ReferenceRow, VehicleView, make_autopilot
from sitl_sim.battery import battery_current_a
from sitl_sim.control import BacksteppingGains, SetpointShaping
from sitl_sim.defaults import (BOOT_CHOICES, CODEC_CHOICES, DEFAULT_BOOT, DEFAULT_CODEC, DEFAULT_PHYSICS_HZ,
                               DEFAULT_SPEEDUP)
from sitl_sim.endpoint import VehicleEndpoint
from sitl_sim.frame_batch import FrameBatch
from sitl_sim.links import LinkGroup
from sitl_sim.lockstep import DEFAULT_LEAD_S, DEFAULT_TIMEOUT_S, LockstepGate
from sitl_sim.param_table import ParamRejected
from sitl_sim.setpoint_batch import FastTarget, SetpointFields, read_setpoints
from sitl_sim.shared_port import PortVoice, SharedPort
from sitl_sim.streams import DUE_TOLERANCE_S
from sitl_sim.sim import MIN_STEPS_PER_FASTEST_TIME_CONSTANT, QuadrotorFleet, hover_state
from sitl_sim.telemetry import FleetTelemetry, PhysicalState
from sitl_sim.traffic import ScriptedSender, TrafficError
from sitl_sim.world import FleetWorld

logger = logging.getLogger(__name__)

# The autopilots' loop: 40 Hz holds the 20 Hz streams and setpoints of a ground station (and
# 10, 5, 4, 2 and 1 Hz) on whole ticks, so every report lands exactly on the GCS's tick grid.
DEFAULT_LOOP_HZ = 40.0
RTF_REPORT_BELOW = 0.95
RTF_WINDOW_S = 5.0
MIN_SLEEP_S = 0.001
STALLED_SPEEDUP = 1.0
"""Lock-step pace while a ground station is stalled (``--speedup`` bounds it too)."""
SETPOINT_MESSAGE_IDS = frozenset({mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                                  mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT})


class FleetError(RuntimeError):
    """The fleet cannot start (a port in use, a bad configuration); the message says which."""


class SetpointStream:
    """The setpoints one vehicle received, on its own clock (sim time): count, span, longest gap."""

    __slots__ = ("count", "first_s", "last_s", "longest_gap_s")

    def __init__(self) -> None:
        self.count = 0
        self.first_s = self.last_s = math.nan
        self.longest_gap_s = 0.0

    def add(self, t_s: float) -> None:
        if self.count:
            self.longest_gap_s = max(self.longest_gap_s, t_s - self.last_s)
        else:
            self.first_s = t_s
        self.count += 1
        self.last_s = t_s

    @property
    def rate_hz(self) -> float | None:
        """Mean rate from the first setpoint to the last (None before two)."""
        return self.rate_until_hz(self.last_s)

    def rate_until_hz(self, end_s: float) -> float | None:
        """Mean rate from this vehicle's first setpoint to ``end_s`` (the fleet's last setpoint): a vehicle the
        ground station stopped feeding early shows it, where :attr:`rate_hz` would not (None before two)."""
        span = end_s - self.first_s
        return (self.count - 1) / span if self.count > 1 and span > 0 else None

    def longest_gap_until_s(self, end_s: float) -> float:
        """The longest gap between setpoints, counting the one from the last to ``end_s``."""
        return max(self.longest_gap_s, end_s - self.last_s) if self.count else math.nan


@dataclass(frozen=True, kw_only=True)
class FleetConfig:
    """How to lay out and serve the fleet. Positions are fleet-frame ENU metres."""

    initial_positions_m: np.ndarray
    origin: GeoPoint
    autopilots: tuple[str, ...]
    bind_host: str = DEFAULT_HOST
    base_port: int = DEFAULT_BASE_PORT
    tcp_base_port: int | None = None
    shared_port: int | None = None  # every vehicle of network k on UDP shared_port + k (sitl_sim.shared_port)
    sysid_base: int = DEFAULT_SYSID_BASE
    outs: tuple[str, ...] = ()
    speedup: float = DEFAULT_SPEEDUP
    physics_hz: float = DEFAULT_PHYSICS_HZ
    loop_hz: float = DEFAULT_LOOP_HZ
    streams_hz: dict[int, float] | None = None  # message id -> rate sent unasked; None: the family's defaults
    impairment: ImpairmentConfig | None = None  # applied to every vehicle's UDP link, both directions
    faults: tuple[Fault, ...] = ()
    signing_key: bytes | None = field(default=None, repr=False)  # 32 bytes: sign and check, see the module
    setpoint_shaping: SetpointShaping | None = None  # None: the paper's vehicle; see sitl_sim.control
    lockstep: bool = False  # never run ahead of the GCS's setpoints, see sitl_sim.lockstep
    lockstep_lead_s: float = DEFAULT_LEAD_S  # how far past a gated vehicle's last setpoint a tick may start, s
    lockstep_timeout_s: float = DEFAULT_TIMEOUT_S  # wall time a silent GCS holds the fleet before it goes on
    boot: str = DEFAULT_BOOT  # how the autopilots boot: sitl_sim.boot.BOOT_CHOICES
    firmware_streams: bool = False  # unasked, stream at the firmware's default rates (unless streams_hz is given)
    world: tuple[ScriptedSender, ...] = ()  # the live world's scripted senders, see sitl_sim.world
    world_start_s: float | None = 0.0  # sim time the world's clock starts; None: at world_start_altitude_m
    world_start_altitude_m: float | None = None  # start when every vehicle is armed at this height, m
    codec: str = DEFAULT_CODEC  # how telemetry is packed: CODEC_CHOICES, see the module

    def __post_init__(self) -> None:
        n = len(self.initial_positions_m)
        if self.codec not in CODEC_CHOICES:
            raise FleetError(f"--codec {self.codec!r}: expected one of {', '.join(CODEC_CHOICES)}")
        if len(self.autopilots) != n:
            raise FleetError(f"--autopilot lists {len(self.autopilots)} autopilots for {n} vehicles")
        if not 1 <= self.sysid_base <= 254:
            raise FleetError(f"--sysid-base {self.sysid_base} must lie in 1..254")
        shared = self.shared_port
        if shared is not None and not (0 < shared and shared + self.network_count - 1 <= 65535):
            raise FleetError(f"shared ports {shared}..{shared + self.network_count - 1} must lie in 1..65535")
        if shared is not None and self.tcp_base_port is not None:
            raise FleetError("--shared-port and --tcp-base-port: give one (the shared port serves UDP only)")
        if not (0 < self.base_port and self.base_port + n - 1 <= 65535):
            raise FleetError(f"ports {self.base_port}..{self.base_port + n - 1} must lie in 1..65535")
        tcp = self.tcp_base_port
        if tcp is not None and not (0 < tcp and tcp + n - 1 <= 65535):
            raise FleetError(f"TCP ports {tcp}..{tcp + n - 1} must lie in 1..65535")
        if not ((math.isfinite(self.speedup) or self.lockstep) and self.speedup > 0):
            raise FleetError(f"--speedup must be positive, got {self.speedup}")
        if self.lockstep and not (math.isfinite(self.lockstep_lead_s) and self.lockstep_lead_s >= 0
                                  and math.isfinite(self.lockstep_timeout_s) and self.lockstep_timeout_s > 0):
            raise FleetError(f"--lockstep-lead must be >= 0 and --lockstep-timeout > 0 seconds, got "
                             f"{self.lockstep_lead_s:g} and {self.lockstep_timeout_s:g}")
        imp = self.impairment
        if self.lockstep and imp is not None and (imp.latency_s or imp.jitter_s or imp.reorder):
            raise FleetError("--latency, --jitter and --reorder need a paced fleet: in lock-step sim time has no "
                             "fixed relation to wall time (--loss and --duplicate work)")
        if self.physics_hz < self.loop_hz:
            raise FleetError(f"--physics-hz {self.physics_hz} must be at least the loop rate {self.loop_hz}")
        if self.firmware_streams and self.streams_hz is not None:
            raise FleetError("--firmware-streams and --stream both say what to stream unasked: give one")
        if self.boot not in BOOT_CHOICES:
            raise FleetError(f"--boot {self.boot!r}: choose from {', '.join(BOOT_CHOICES)}")
        if self.signing_key is not None and len(self.signing_key) != KEY_BYTES:
            raise FleetError(f"the signing key must be {KEY_BYTES} bytes, got {len(self.signing_key)}")
        last = self.sysid_base + min(n, self.network_size) - 1
        for fault in self.faults:
            if not self.sysid_base <= fault.system_id <= last:
                raise FleetError(f"{fault}: no vehicle has system id {fault.system_id} "
                                 f"(the fleet's first network has {self.sysid_base}..{last})")

    @property
    def network_count(self) -> int:
        """How many MAVLink networks the fleet needs: each holds at most the 254 - sysid_base + 1 system ids."""
        return -(-len(self.initial_positions_m) // (255 - self.sysid_base))

    @property
    def network_size(self) -> int:
        """Vehicles per network: the fleet split evenly (1000 vehicles: four networks of 250)."""
        return -(-len(self.initial_positions_m) // self.network_count)

    def network_of(self, index: int) -> int:
        """The network of vehicle ``index`` (0 for a fleet of up to 254 - sysid_base + 1 vehicles)."""
        return index // self.network_size

    def system_id_of(self, index: int) -> int:
        """The system id of vehicle ``index``, within its network."""
        return self.sysid_base + index % self.network_size


@dataclass(frozen=True)
class Fault:
    """A scheduled failure of one vehicle, in sim time.

    ``kill``: from ``start_s`` on, the vehicle is gone, as after a crash or a power loss: motors
    off, radio silent both ways, for good. ``outage``: its radio is silent both ways from
    ``start_s`` to ``end_s`` while its autopilot flies on (and runs its own failsafes). Times
    count from the fleet's start, or with ``after_arming`` from the vehicle's first arming
    (a ground station takes a varying time to connect; the flight starts at the arming).
    """

    kind: str  # "kill" or "outage"
    system_id: int
    start_s: float
    end_s: float = math.inf
    after_arming: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("kill", "outage"):
            raise FleetError(f"unknown fault {self.kind!r}; expected kill or outage")
        if not (math.isfinite(self.start_s) and 0 <= self.start_s < self.end_s):
            raise FleetError(f"{self}: the fault needs 0 <= start < end")

    def __str__(self) -> str:
        span = f"{self.start_s:g}" if self.kind == "kill" else f"{self.start_s:g}:{self.end_s:g}"
        return f"--{self.kind} {self.system_id}@{'+' if self.after_arming else ''}{span}"

    def silences(self, t_s: float, armed_at_s: float | None) -> bool:
        """Whether the vehicle's radio is down at sim time ``t_s`` (it first armed at ``armed_at_s``)."""
        if self.after_arming:
            if armed_at_s is None:
                return False
            t_s -= armed_at_s
        return self.start_s <= t_s < self.end_s


class SitlFleet:
    """The vehicles, their physics and their MAVLink endpoints.

    ``setpoints[i]`` counts the SET_POSITION_TARGET_* vehicle i received (:class:`SetpointStream`).
    """

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        pos = np.asarray(config.initial_positions_m, float).reshape(-1, 3)
        self.sim = QuadrotorFleet(hover_state(pos), physics_hz=config.physics_hz, shaping=config.setpoint_shaping)
        self.dt_s = 1.0 / config.loop_hz
        self.autopilots = [make_autopilot(family, system_id=config.system_id_of(i), home_enu_m=pos[i],
                                          boot=config.boot)
                           for i, family in enumerate(config.autopilots)]
        for i, ap in enumerate(self.autopilots):
            ap.set_tick(self.dt_s)
            self._sync_gains(i)
            ap.params.on_change(lambda name, value, i=i: self._param_changed(i, name))
        self.endpoints: list[VehicleEndpoint] = []
        self.links: list[Link] = []
        self.ports: list[SharedPort] = []  # with --shared-port: one per network
        self._home_enu_m = pos.copy()
        self.setpoints = [SetpointStream() for _ in self.autopilots]
        self.real_time_factor = 1.0
        self.lowest_real_time_factor: float | None = None
        self.run_wall_s = 0.0
        self.run_sim_s = 0.0
        # A fault names a vehicle by its system id in the first network.
        self._faults = [[f for f in config.faults if f.system_id == ap.system_id and config.network_of(i) == 0]
                        for i, ap in enumerate(self.autopilots)]
        self._killed = [False] * len(self.autopilots)
        self._armed_at_s: list[float | None] = [None] * len(self.autopilots)
        self.radio_up = [True] * len(self.autopilots)
        self.dropped_in_outage = 0
        self.gate = LockstepGate(len(self.autopilots), lead_s=config.lockstep_lead_s,
                                 timeout_s=config.lockstep_timeout_s) if config.lockstep else None
        self._setpoint_waiter: asyncio.Future[None] | None = None
        self._holding: set[int] = set()  # the vehicles the waiter waits for
        self._rows: list[ReferenceRow | None] = [None] * len(self.autopilots)  # what sim.reference holds
        self.consumed_mah = np.zeros(len(self.autopilots))  # each battery's charge drawn, mAh
        self._stream_due_s = np.zeros(len(self.autopilots))  # each vehicle's StreamSchedule.next_due_s, s
        self.world: FleetWorld | None = None  # set by open() when the config has a live world
        # A signing fleet packs message by message: a batch would change the order of the signatures' timestamps.
        self._batching = config.codec == "batch" and config.signing_key is None
        # --codec batch: the raw setpoint frames of each datagram since they were last read, with their link
        # and the delivery they are owed (see _take_setpoints_raw).
        self._pending_setpoints: list[tuple[list[bytes], Link, Callable[[SetpointFields | mavlink.MAVLink_message],
                                                                         None], int]] = []
        # --codec batch: per link taking setpoints raw, target_system -> the one vehicle a setpoint reaches by it
        # (-1: a broadcast on a shared port, or nobody), see sitl_sim.setpoint_batch.read_setpoints.
        self._route_tables: list[np.ndarray] = []
        self._route_array: np.ndarray | None = None  # the tables stacked, made at the first setpoint
        self._takes_local_ned = np.array([mavlink.MAV_FRAME_LOCAL_NED in ap.facts.local_frames
                                          for ap in self.autopilots], bool)
        self._refresh_states()

    @property
    def now_s(self) -> float:
        return self.sim.t_s

    async def open(self) -> None:
        """Bind every vehicle's UDP port (and TCP port if asked), or each network's shared port;
        FleetError names a busy one."""
        cfg = self.config
        signing = None if cfg.signing_key is None else SigningConfig(key=cfg.signing_key,
                                                                     allow_unsigned=READ_ONLY_MESSAGES)
        voices = await self._open_shared_ports(signing) if cfg.shared_port is not None else None
        for i, ap in enumerate(self.autopilots):
            links: list[Link] = []
            if voices is None:
                links = await self._open_vehicle_links(i, signing)
                link: Link | LinkGroup | PortVoice = links[0] if len(links) == 1 else LinkGroup(links)
            else:
                link = voices[i]
            endpoint = VehicleEndpoint(autopilot=ap, link=link, fleet_origin=cfg.origin,
                                       clock=lambda: self.sim.t_s, read_state=lambda i=i: self._telemetry.row(i),
                                       default_intervals_s=self._unasked_intervals_s(ap),
                                       read_consumed_mah=lambda i=i: float(self.consumed_mah[i]), fleet_index=i)
            endpoint.streams.bind_next_due(self._stream_due_s, i)
            endpoint.param_server.validate = self._param_validator(i)
            if signing is not None:
                counted = links or [voices[i].port.link]
                endpoint.count_signing_rejects = lambda links=counted: sum(one.stats.signing_rejects for one in links)
            self.endpoints.append(endpoint)
        if cfg.world:
            try:
                self.world = FleetWorld(cfg.world, self.endpoints, origin=cfg.origin, start_s=cfg.world_start_s,
                                        start_altitude_m=cfg.world_start_altitude_m)
            except TrafficError as exc:
                await self.close()
                raise FleetError(str(exc)) from exc

    async def _open_vehicle_links(self, index: int, signing: SigningConfig | None) -> list[Link]:
        """Vehicle ``index``'s own UDP link, and its TCP link if asked."""
        cfg = self.config
        ap = self.autopilots[index]
        urls = [f"udpin:{cfg.bind_host}:{cfg.base_port + index}"]
        if cfg.tcp_base_port is not None:
            urls.append(f"tcpin:{cfg.bind_host}:{cfg.tcp_base_port + index}")
        links: list[Link] = []
        for url in urls:
            try:
                links.append(await open_link(url, source_system=ap.system_id,
                                             source_component=mavlink.MAV_COMP_ID_AUTOPILOT1,
                                             on_message=lambda msg, i=index: self._on_message(i, msg),
                                             clock=time.monotonic, name=f"vehicle {ap.system_id}",
                                             signing=signing))
            except LinkOpenError as exc:
                self.links.extend(links)
                await self.close()
                raise FleetError(f"cannot bind {url} for vehicle {ap.system_id}: {exc}") from exc
        self._serve_outs_and_impair(links[0], seed_id=ap.system_id)
        self._take_setpoints_raw(links[0], lambda msg, i=index: self._on_message(i, msg),
                                 {0: index, ap.system_id: index})
        for other in links[1:]:
            share_replay_window(links[0].mav, other.mav)  # a frame heard on UDP is a replay on TCP
        self.links.extend(links)
        return links

    async def _open_shared_ports(self, signing: SigningConfig | None) -> list[PortVoice]:
        """One shared port per network (``shared_port + k``); each vehicle's voice on its network's port."""
        cfg = self.config
        assert cfg.shared_port is not None
        voices: list[PortVoice] = []
        for k in range(cfg.network_count):
            members = [i for i in range(len(self.autopilots)) if cfg.network_of(i) == k]
            url = f"udpin:{cfg.bind_host}:{cfg.shared_port + k}"
            try:
                port = await SharedPort.open(url, [self.autopilots[i].system_id for i in members],
                                             deliver=lambda index, msg, first=members[0]: self._on_message(
                                                 first + index, msg),
                                             clock=lambda: self.sim.t_s, signing=signing)
            except LinkOpenError as exc:
                await self.close()
                raise FleetError(f"cannot bind {url} for network {k}: {exc}") from exc
            self._serve_outs_and_impair(port.link, seed_id=k)
            self._take_setpoints_raw(port.link, port.on_message,
                                     {self.autopilots[i].system_id: i for i in members})  # target 0: to all
            self.ports.append(port)
            self.links.append(port.link)
            voices += port.voices
        return voices

    def _serve_outs_and_impair(self, link: Link, *, seed_id: int) -> None:
        """Stream ``link`` to every ``--out`` too, and impair it if asked (seeded by ``seed_id``)."""
        cfg = self.config
        for out in cfg.outs:
            link.add_destination(*_host_port(out))
        if cfg.impairment is not None and cfg.impairment.active:
            assert isinstance(link, UdpLink)
            # One seed per link, so vehicles do not lose the same packets in lock-step.
            link.impair(cfg.impairment, seed=cfg.impairment.seed * 256 + seed_id,
                        time_scale=1.0 / cfg.speedup if math.isfinite(cfg.speedup) else 1.0)

    def _take_setpoints_raw(self, link: Link, on_message: Callable[[mavlink.MAVLink_message | SetpointFields], None],
                            reaches: Mapping[int, int]) -> None:
        """``--codec batch``: ``link`` hands its SET_POSITION_TARGET_LOCAL_NED over undecoded; they wait for the
        next tick, or for the next decoded message, and are then read all at once (:mod:`sitl_sim.setpoint_batch`)
        and given to ``on_message`` in the order they came, as the decoded ones are.

        Sim time stands still between ticks, so a setpoint handled at the tick is handled at the sim time it
        arrived at; a decoded message (a mode change, say) first has the setpoints before it handled. In
        lock-step each datagram's are read at once: the fleet waits for them.

        ``reaches``: target_system -> the fleet index of the one vehicle ``on_message`` hands such a setpoint to
        (the rest, broadcasts on a shared port say, are handed to ``on_message`` one by one)."""
        if self.config.codec != "batch":
            return
        table = np.full(256, -1, np.int64)
        for system_id, index in reaches.items():
            table[system_id] = index
        route = len(self._route_tables)
        self._route_tables.append(table)
        self._route_array = None

        def receive(frames: list[bytes], _origin: object) -> None:
            self._pending_setpoints.append((frames, link, on_message, route))
            if self.gate is not None:
                self._handle_pending_setpoints()

        link.take_raw((mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,), receive)

    def _handle_pending_setpoints(self) -> None:
        """Read the setpoints taken raw since the last call in one pass and hand each to its vehicle, in order."""
        pending, self._pending_setpoints = self._pending_setpoints, []
        frames = [frame for datagram, _, _, _ in pending for frame in datagram]
        owners = [(link, on_message) for datagram, link, on_message, _ in pending for _ in datagram]
        route_of = np.fromiter((route for datagram, _, _, route in pending for _ in datagram), np.int64, len(frames))
        if self._route_array is None:
            self._route_array = np.stack(self._route_tables)
        # A frame the batch decoder does not take is decoded by its own link.
        items = read_setpoints(frames, lambda k: owners[k][0].decode_raw(frames[k]), route_tables=self._route_array,
                               route_of=route_of, home_enu_m=self._home_enu_m, takes_local_ned=self._takes_local_ned)
        radio_up, endpoints = self.radio_up, self.endpoints
        for item, (link, on_message) in zip(items, owners):
            if item is None:  # the link counted it received; neither decoder can read it
                link.stats.parse_errors += 1
                continue
            try:
                if item.__class__ is FastTarget:
                    # What _on_message and the endpoint's handler do with it, the frame and values checked.
                    index = item.index
                    if not radio_up[index]:
                        self.dropped_in_outage += 1
                        continue
                    self._note_setpoint(index)
                    endpoints[index].offer_local_target(item.target)
                else:
                    on_message(item)
            except Exception:  # as the link's own dispatch: one bad handler does not lose the rest
                link.stats.callback_errors += 1
                logger.exception("link %s: on_message failed on a setpoint", link.name)

    def _unasked_intervals_s(self, ap: Autopilot) -> Mapping[int, float] | None:
        """What ``ap`` streams before a ground station asks: ``--stream``, the firmware's rates, or (None) its own."""
        cfg = self.config
        if cfg.streams_hz is not None:
            return {msg_id: 1.0 / hz for msg_id, hz in cfg.streams_hz.items()}
        return ap.facts.firmware_intervals_s if cfg.firmware_streams else None

    def _on_message(self, index: int, msg: mavlink.MAVLink_message | SetpointFields) -> None:
        if self._pending_setpoints and msg.__class__ is not SetpointFields:
            self._handle_pending_setpoints()  # the setpoints that came before it first
        if not self.radio_up[index]:
            self.dropped_in_outage += 1
            return
        if msg.get_msgId() in SETPOINT_MESSAGE_IDS:
            self._note_setpoint(index)
        self.endpoints[index].on_message(msg)

    def _note_setpoint(self, index: int) -> None:
        """Vehicle ``index`` received a SET_POSITION_TARGET_* now: its setpoint stream, and in lock-step the gate."""
        self.setpoints[index].add(self.sim.t_s)
        if self.gate is not None:
            self.gate.note_setpoint(index, self._answered_s(index))
            waiter = self._setpoint_waiter
            holding = self._holding
            holding.discard(index)
            # Wake the fleet only when the last vehicle holding it has its setpoint, not on each.
            if waiter is not None and not holding and not waiter.done():
                waiter.set_result(None)

    def _answered_s(self, index: int) -> float:
        """Lock-step: the sim time a setpoint arriving now counts for, see :mod:`sitl_sim.lockstep`: the
        vehicle's last position report if it went out in the last tick, else now."""
        now = self.sim.t_s
        report_s = self.endpoints[index].streams.position_report_s
        return report_s if report_s is not None and report_s >= now - self.dt_s - 1e-9 else now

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

    def _param_changed(self, index: int, name: str) -> None:
        if name.startswith("BS_LAMBDA") or name == self.autopilots[index].facts.tilt.name:
            self._sync_gains(index)

    def _sync_gains(self, index: int) -> None:
        ap = self.autopilots[index]
        lambdas = tuple(ap.params[f"BS_LAMBDA{k}"] for k in range(1, 13))
        self.sim.set_gains(index, BacksteppingGains(lambdas=lambdas, tilt_limit_rad=ap.tilt_limit_rad))

    def _refresh_states(self) -> None:
        """Snapshot the fleet after the physics advance; endpoints and autopilots read this until the next."""
        sim = self.sim
        self._thrust_n = thrust = sim.params.thrust_factor_ns2 * (sim.rotor_speeds_radps ** 2).sum(axis=1)
        self._telemetry = FleetTelemetry(state=sim.state.copy(), thrust_n=thrust, home_enu_m=self._home_enu_m,
                                         origin=self.config.origin)

    def tick(self) -> None:
        """One loop period of sim time: autopilots, physics, telemetry."""
        if self._pending_setpoints:
            self._handle_pending_setpoints()
        now = self.sim.t_s
        snapshot = self._telemetry
        # Each vehicle's rows as views made in one call each (the snapshot is never written): indexing
        # the arrays vehicle by vehicle costs more than the autopilots' own tests.
        pos, vel = list(snapshot.state[:, 0:3]), list(snapshot.state[:, 6:9])
        yaw = snapshot.state[:, 5].tolist()
        on_ground = snapshot.on_ground
        rows = self._rows
        faults, killed, endpoints = self._faults, self._killed, self.endpoints
        ref = self.sim.reference
        armed = []
        motors_on = []
        for i, ap in enumerate(self.autopilots):
            if faults[i]:
                self._apply_faults(i, now)
            row, motors = ap.update(now, VehicleView(pos_m=pos[i], vel_mps=vel[i], yaw_rad=yaw[i],
                                                     on_ground=on_ground[i]))
            motors_on.append(motors and not killed[i])
            armed.append(ap.armed)
            if row is not rows[i]:  # in OFFBOARD/GUIDED, once per setpoint
                rows[i] = endpoints[i].telemetry.reference = row
                ref.pos_m[i], ref.vel_mps[i], ref.acc_mps2[i] = row.pos_m, row.vel_mps, row.acc_mps2
                ref.track_pos[i], ref.track_yaw[i] = row.track_pos, row.track_yaw
                ref.yaw_rad[i], ref.yaw_rate_radps[i] = row.yaw_rad, row.yaw_rate_radps
        self.sim.motors_on[:] = motors_on  # one assignment, not one numpy item write per vehicle
        self.sim.advance(self.dt_s)
        self._refresh_states()
        # The batteries drain on the thrust and the arming after the tick, all in one array operation.
        self.consumed_mah += battery_current_a(self._thrust_n, armed) * (self.dt_s / 3.6)
        now = self.sim.t_s
        snapshot = self._telemetry
        radio_up = self.radio_up
        states: list[PhysicalState | None] = [None] * len(self.endpoints)  # made for the vehicles that send
        # Every vehicle's position report before anyone's other streams: the ground station's
        # control tick waits for the reports, and the rest is sent while it computes.
        ports = self.ports
        for port in ports:
            port.link.cork()
        self._send_phase(now, states, reports_only=True)
        for port in ports:  # the reports leave packed, before the rest is built
            port.link.uncork()
            port.link.cork()
        if self.world is not None:  # after the reports; before the other streams, which forward its ADS-B
            self.world.tick(now, heights_m=snapshot.state[:, 2].tolist(), armed=armed, radio_up=radio_up)
        self._send_phase(now, states, reports_only=False)
        for port in ports:
            port.link.uncork()

    def _send_phase(self, now_s: float, states: list[PhysicalState | None], *, reports_only: bool) -> None:
        """Every vehicle whose radio is up sends what is due (``reports_only``: its reports): message by
        message (``--codec pymavlink``), or through one :class:`FrameBatch` for the fleet.

        Only the vehicles with something to send are called: a stream due (one array comparison over the
        fleet's due times), an autopilot event to say, a mission poll due; a signing fleet calls every vehicle
        (its reports of rejected packets have their own clock). ``states``: each vehicle's row of the snapshot,
        filled in here as needed."""
        endpoints = self.endpoints
        due = (now_s >= self._stream_due_s - DUE_TOLERANCE_S).tolist()
        every = self.config.signing_key is not None
        batch = FrameBatch(self._telemetry, now_s) if self._batching else None
        snapshot = self._telemetry
        for i, (endpoint, up, stream_due) in enumerate(zip(endpoints, self.radio_up, due)):
            # The endpoint's own tests of send_due, made here for the fleet: most vehicles on most ticks have nothing.
            if up and (stream_due or every or endpoint.autopilot.events or now_s >= endpoint.mission.next_poll_s):
                state = states[i]
                if state is None:
                    state = states[i] = snapshot.row(i)
                endpoint.send_due(now_s, state, reports_only=reports_only, batch=batch)
        if batch is not None:
            batch.flush()

    def _apply_faults(self, index: int, now_s: float) -> None:
        """Bring vehicle ``index``'s scheduled kill or outage into effect at sim time ``now_s``."""
        if self._armed_at_s[index] is None and self.autopilots[index].armed:
            self._armed_at_s[index] = now_s
        armed_at = self._armed_at_s[index]
        down = any(f.silences(now_s, armed_at) for f in self._faults[index])
        if down != (not self.radio_up[index]):
            logger.warning("vehicle %d: radio %s at %.2f s", self.autopilots[index].system_id,
                           "down" if down else "up again", now_s)
        self.radio_up[index] = not down
        if not self._killed[index] and any(f.kind == "kill" and f.silences(now_s, armed_at)
                                           for f in self._faults[index]):
            self._killed[index] = True
            logger.warning("vehicle %d: killed at %.2f s (motors off, radio silent)",
                           self.autopilots[index].system_id, now_s)

    def _gated(self) -> list[bool]:
        """Which vehicles a ground station controls (lock-step waits only for them); the others'
        setpoint times are forgotten, so one that comes back counts from its next setpoint."""
        gate = self.gate
        assert gate is not None
        gated = []
        for i, ap in enumerate(self.autopilots):
            controlled = ap.armed and ap.behaviour is Behaviour.EXTERNAL and self.radio_up[i] and not self._killed[i]
            if not controlled and gate.setpoint_s[i] != -math.inf:
                gate.forget(i)
            gated.append(controlled)
        return gated

    async def _wait_for_setpoints(self, stop: asyncio.Event) -> None:
        """Lock-step: hold the next tick until the gate opens, stalling who holds it past its timeout."""
        gate = self.gate
        assert gate is not None
        now = self.sim.t_s
        gated = self._gated()
        holding = gate.holding(now, gated)
        if not holding:
            return
        loop = asyncio.get_running_loop()
        start = loop.time()
        deadline = start + gate.timeout_s
        while holding and not stop.is_set():
            remaining = deadline - loop.time()
            if remaining <= 0:
                gate.stall(holding)
                logger.info("lock-step: no setpoint for %d vehicles within %g s of wall time at %.2f s; going on",
                            len(holding), gate.timeout_s, now)
                break
            # One future for the setpoints of all who hold the tick, not an Event and a task per wait:
            # this runs 20 times a sim second.
            waiter = self._setpoint_waiter = loop.create_future()
            self._holding = set(holding)
            timer = loop.call_later(remaining, lambda: waiter.done() or waiter.set_result(None))
            try:
                await waiter
            finally:
                timer.cancel()
                self._setpoint_waiter = None
                self._holding = set()
            holding = gate.holding(now, gated)
        gate.waited_wall_s += loop.time() - start

    async def run(self, stop: asyncio.Event) -> None:
        """Tick until ``stop`` is set, pacing sim time to ``speedup`` × wall time (lock-step: at most that)."""
        loop = asyncio.get_running_loop()
        speedup = self.config.speedup
        lockstep = self.gate is not None
        wall0, sim0 = loop.time(), self.sim.t_s
        start_wall, start_sim = wall0, sim0
        window_wall, window_sim = wall0, sim0
        pace = speedup
        while not stop.is_set():
            if lockstep:
                await self._wait_for_setpoints(stop)
                # A stalled ground station's vehicles time out in real time, as they would for real:
                # one that was only slow (a busy machine) answers again before its failsafe trips.
                wanted = min(speedup, STALLED_SPEEDUP) if any(self.gate.stalled) else speedup
                if wanted != pace:
                    pace = wanted
                    wall0, sim0 = loop.time(), self.sim.t_s
            self.tick()
            wall_now = loop.time()
            delay = wall0 + (self.sim.t_s - sim0) / pace - wall_now
            if delay < -1.0 or (lockstep and delay < 0.0):
                # Far behind (or, in lock-step, behind after a wait): re-anchor instead of bursting to catch up.
                wall0, sim0 = wall_now, self.sim.t_s
            if wall_now - window_wall >= RTF_WINDOW_S:
                self.real_time_factor = (self.sim.t_s - window_sim) / (wall_now - window_wall) / speedup
                lowest = self.lowest_real_time_factor
                self.lowest_real_time_factor = self.real_time_factor if lowest is None else min(lowest,
                                                                                                self.real_time_factor)
                if self.real_time_factor < RTF_REPORT_BELOW and not lockstep:
                    logger.warning("sitl-fleet is behind: real-time factor %.2f at --speedup %g",
                                   self.real_time_factor, speedup)
                window_wall, window_sim = wall_now, self.sim.t_s
            self.run_wall_s, self.run_sim_s = wall_now - start_wall, self.sim.t_s - start_sim
            # The selector sleeps whole milliseconds: a shorter sleep would stretch every tick to
            # 1 ms of wall time (a tick is 0.5 ms at --speedup 40), so run ahead by that much instead.
            await asyncio.sleep(delay if delay >= MIN_SLEEP_S else 0.0)

    def summary(self) -> str:
        """One line on the run so far: real-time factor, and the setpoint rate the vehicles received."""
        if self.gate is not None:
            # In lock-step the speed-up is what the run achieved (sim time / wall time), --speedup a bound.
            ratio = self.run_sim_s / self.run_wall_s if self.run_wall_s > 0 else math.nan
            line = (f"{self.run_sim_s:.1f} s of sim time in {self.run_wall_s:.1f} s wall, lock-step at "
                    f"{ratio:.2f}x (--speedup {self.config.speedup:g}), waited {self.gate.waited_wall_s:.1f} s "
                    f"for setpoints, {self.gate.stalls} stalls")
        else:
            rtf = self.run_sim_s / self.run_wall_s / self.config.speedup if self.run_wall_s > 0 else math.nan
            lowest = f", lowest {RTF_WINDOW_S:g} s window {self.lowest_real_time_factor:.3f}" \
                if self.lowest_real_time_factor is not None else ""
            line = (f"{self.run_sim_s:.1f} s of sim time in {self.run_wall_s:.1f} s wall, real-time factor "
                    f"{rtf:.3f} at --speedup {self.config.speedup:g}{lowest}")
        if self.run_sim_s > 0:
            sent = sum(link.stats.tx_packets for link in self.links)
            line += f"; sent {sent / len(self.autopilots) / self.run_sim_s:.1f} packets/s per vehicle"
        impairments = [imp for link in self.links if isinstance(link, UdpLink)
                       for imp in (link.rx_impairment, link.tx_impairment) if imp is not None]
        if impairments:
            line += (f"; impairment dropped {sum(i.dropped for i in impairments)}, duplicated "
                     f"{sum(i.duplicated for i in impairments)}, reordered {sum(i.reordered for i in impairments)} "
                     "packets")
        if self.dropped_in_outage:
            line += f"; {self.dropped_in_outage} packets received during outages ignored"
        if self.world is not None:
            line += f"; {self.world.summary()}"
        if self.config.signing_key is not None:
            line += f"; signing rejected {sum(link.stats.signing_rejects for link in self.links)} packets"
        streams = [s for s in self.setpoints if s.rate_hz is not None]
        if streams:
            end_s = max(s.last_s for s in streams)
            rates = [s.rate_until_hz(end_s) or 0.0 for s in streams]
            gap_s = max(s.longest_gap_until_s(end_s) for s in streams)
            line += (f"; setpoints to {len(streams)}/{len(self.setpoints)} vehicles at {min(rates):.2f}-"
                     f"{max(rates):.2f} Hz of sim time from each one's first to the fleet's last, "
                     f"longest gap {gap_s:.2f} s")
        return line

    def input_summary(self) -> str:
        """One line on what the vehicles received: messages, and what they dropped or refused.

        ``unparsable``: datagrams or stream bytes that held no valid message (garbage, bad CRC,
        unknown id, truncated); ``handler errors``: exceptions while handling a message (a bug);
        ``setpoints rejected``: SET_POSITION_TARGET_* refused (frame, values, or state).
        """
        stats = [link.stats for link in self.links]
        return (f"received {sum(s.rx_packets for s in stats)} messages; dropped {sum(s.parse_errors for s in stats)} "
                f"unparsable, {sum(s.callback_errors for s in stats)} handler errors; "
                f"{sum(e.rejected_packets for e in self.endpoints)} setpoints rejected")

    async def close(self) -> None:
        for link in self.links:
            await link.aclose()
        self.links.clear()
        self.ports.clear()


def _host_port(url: str) -> tuple[str, int]:
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in ("udp", "udpout") or not host or not port.isdigit():
        raise FleetError(f"--out {url!r}: expected udp:HOST:PORT")
    return host, int(port)
