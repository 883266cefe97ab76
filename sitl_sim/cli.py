"""``sitl-fleet``: serve a fleet of simulated quadrotors as MAVLink autopilots over UDP.

``--signing-key`` turns on MAVLink 2 signing (see :mod:`sitl_sim.fleet`): the vehicles sign
all they send and obey only signed commands; a ground station without the key can still
watch them and read their parameters.
"""
from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from protocol.cli_types import (OneLineParser, non_negative, port, positive_float, positive_int, probability, signing_key,
                                system_id)
from protocol.defaults import DEFAULT_BASE_PORT, DEFAULT_HOST, DEFAULT_REORDER_HOLD_S, DEFAULT_SPIN_S, DEFAULT_SYSID_BASE
from sitl_sim.defaults import (BOOT_CHOICES, CODEC_CHOICES, DEFAULT_BOOT, DEFAULT_CODEC, DEFAULT_PHYSICS_HZ,
                               DEFAULT_SPEEDUP)
from sitl_sim.lockstep import DEFAULT_LEAD_S, DEFAULT_TIMEOUT_S

if TYPE_CHECKING:
    import numpy as np

    from protocol.frames import GeoPoint
    from protocol.link import Direction
    from protocol.tlog import TlogWriter
    from gcs.scenarios.scenario import Scenario
    from sitl_sim.fleet import Fault, FleetConfig, SitlFleet

# PX4 SITL's default home (Zürich), used when neither --home nor a scenario gives one: deg, deg, m AMSL.
DEFAULT_HOME_LAT_LON_ALT = (47.397742, 8.545594, 488.0)
DEFAULT_COUNT = 1
WORLD_START_UP = "up"
GRID_SPACING_M = 5.0


def _home(text: str) -> GeoPoint:
    from protocol.frames import GeoPoint

    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT, got {text!r}") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"{text!r} is not a valid position")
    return GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=alt)


def _stream(text: str) -> tuple[int, float]:
    from protocol.dialect import mavlink
    from sitl_sim.telemetry import STREAMED

    name, _, rate = text.partition("=")
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name.strip().upper()}", None)
    if msg_id not in STREAMED:
        names = ", ".join(mavlink.mavlink_map[i].msgname for i in STREAMED)
        raise argparse.ArgumentTypeError(f"{name!r} is not a streamed message; choose from {names}")
    try:
        hz = float(rate)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=HZ, got {text!r}") from None
    if not (math.isfinite(hz) and hz > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: the rate must be a positive number of Hz")
    return msg_id, hz


def _shaping(text: str):
    from sitl_sim.control import SetpointShaping

    try:
        accel, jerk = (float(v) for v in text.split(","))
        return SetpointShaping(accel_max_mps2=accel, jerk_max_mpss=jerk)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ACCEL,JERK (two positive numbers, m/s² and m/s³), "
                                         f"got {text!r}") from None


def _shard(text: str) -> tuple[int, int]:
    k, _, m = text.partition("/")
    if not (k.isdigit() and m.isdigit() and int(k) < int(m)):
        raise argparse.ArgumentTypeError(f"expected K/M with 0 <= K < M, got {text!r}")
    return int(k), int(m)


def _fault(kind: str) -> Callable[[str], Fault]:
    def parse(text: str) -> Fault:
        from sitl_sim.fleet import Fault, FleetError

        sysid, _, when = text.partition("@")
        after_arming = when.startswith("+")
        start, _, end = when.removeprefix("+").partition(":")
        try:
            if kind == "kill":
                if end:
                    raise ValueError
                return Fault(kind, int(sysid), float(start), after_arming=after_arming)
            return Fault(kind, int(sysid), float(start), float(end), after_arming=after_arming)
        except (ValueError, FleetError):
            form = "SYSID@[+]T" if kind == "kill" else "SYSID@[+]T0:T1 with 0 <= T0 < T1"
            raise argparse.ArgumentTypeError(f"expected {form} (seconds of sim time; +: after the vehicle's "
                                             f"first arming), got {text!r}") from None
    return parse


def _world_start(text: str) -> str | float:
    return text if text == WORLD_START_UP else non_negative(f"seconds of sim time (or {WORLD_START_UP})")(text)


def _parent_pid(text: str) -> int:
    from sitl_sim.parent_watch import exists

    if not text.isdigit() or int(text) <= 1:
        raise argparse.ArgumentTypeError(f"expected a process id above 1, got {text!r}")
    if not exists(int(text)):
        raise argparse.ArgumentTypeError(f"no process {text}")
    return int(text)


def _autopilots(text: str) -> list[str]:
    from sitl_sim.autopilot import AUTOPILOTS

    names = [name.strip() for name in text.split(",")]
    for name in names:
        if name not in AUTOPILOTS:
            raise argparse.ArgumentTypeError(f"unknown autopilot {name!r}; choose from {', '.join(AUTOPILOTS)}")
    return names


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="sitl-fleet", description=__doc__)
    layout = parser.add_mutually_exclusive_group()
    layout.add_argument("--count", type=positive_int,
                        help=f"number of vehicles, on a {GRID_SPACING_M:g} m grid (default {DEFAULT_COUNT})")
    layout.add_argument("--scenario", help="place the vehicles as scenario NAME or file PATH does")
    parser.add_argument("--shard", type=_shard, metavar="K/M",
                        help="serve only the K-th of M equal slices of the scenario's vehicles (K from 0), for a "
                             "fleet split over several sitl-fleet processes or machines")
    parser.add_argument("--bind", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    parser.add_argument("--base-port", type=port, default=DEFAULT_BASE_PORT,
                        help=f"vehicle i listens on UDP base-port+i (default {DEFAULT_BASE_PORT})")
    parser.add_argument("--tcp-base-port", type=port, metavar="P",
                        help="vehicle i is also served on TCP P+i (ArduPilot SITL's 5760 style), same telemetry")
    parser.add_argument("--shared-port", type=port, metavar="P",
                        help="serve every vehicle on the one UDP port P, as a router does (a fleet of several "
                             "networks: network k on P+k), each tick's frames packed several to a datagram; "
                             "instead of one port per vehicle")
    parser.add_argument("--sysid-base", type=system_id, default=DEFAULT_SYSID_BASE,
                        help=f"system id of vehicle 0 (default {DEFAULT_SYSID_BASE}); a fleet with more vehicles "
                             "than system ids from there to 254 is several networks of equal size, each numbered "
                             "from it (--count 1000: four networks of 250)")
    parser.add_argument("--home", type=_home, help="fleet origin LAT,LON,ALT (deg, deg, m AMSL)")
    parser.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                        help="also stream every vehicle to this address (repeatable)")
    parser.add_argument("--speedup", type=positive_float,
                        help=f"sim time / wall time (default {DEFAULT_SPEEDUP:g}; with --lockstep an upper bound, "
                             "default none)")
    parser.add_argument("--lockstep", action="store_true",
                        help="run sim time as fast as the CPU allows, but never more than --lockstep-lead ahead of "
                             "the setpoints of the vehicles a ground station controls (OFFBOARD / GUIDED); "
                             "see sitl_sim.lockstep")
    parser.add_argument("--lockstep-lead", type=non_negative("seconds"), default=DEFAULT_LEAD_S, metavar="S",
                        help=f"how far past a controlled vehicle's setpoint time (the position report its newest "
                             f"setpoint answers) a tick may start, s of sim time (default {DEFAULT_LEAD_S:g}: one "
                             f"tick of the 40 Hz loop, the reaction of a paced fleet; 0.05 overlaps the fleet's "
                             f"ticks with a 20 Hz ground station's work, faster, each answer acting one tick later)")
    parser.add_argument("--lockstep-timeout", type=positive_float, default=DEFAULT_TIMEOUT_S, metavar="S",
                        help=f"wall time a silent ground station holds the fleet before sim time goes on without "
                             f"it, in real time until it answers, so the failsafes run (default "
                             f"{DEFAULT_TIMEOUT_S:g} s)")
    parser.add_argument("--busy-poll", action="store_true",
                        help=f"poll the sockets for up to {DEFAULT_SPIN_S * 1000:g} ms before sleeping in each wait "
                             "(a core kept busy): with --lockstep and a gcs run --busy-poll on the same machine, the "
                             "two answer each other at once instead of waking a sleeping core")
    parser.add_argument("--physics-hz", type=positive_float, default=DEFAULT_PHYSICS_HZ,
                        help=f"physics and control rate (default {DEFAULT_PHYSICS_HZ:g})")
    parser.add_argument("--setpoint-shaping", type=_shaping, metavar="ACCEL,JERK",
                        help="shape the horizontal setpoints as ArduCopter's position controller does, with this "
                             "acceleration (m/s²) and jerk (m/s³) limit, before the vehicle tracks them: 2.5,5 are "
                             "ArduCopter 4.7's WPNAV_ACCEL and PSC_JERK_XY (default: none, the paper's vehicle)")
    parser.add_argument("--tlog", type=Path, metavar="PATH",
                        help="record every MAVLink packet the vehicles send and receive to this .tlog")
    parser.add_argument("--stream", type=_stream, action="append", metavar="NAME=HZ",
                        help="send this message at this rate before any GCS asks, instead of the autopilot's "
                             "default streams (repeatable: --stream HEARTBEAT=1 --stream LOCAL_POSITION_NED=20)")
    parser.add_argument("--codec", choices=CODEC_CHOICES, default=DEFAULT_CODEC,
                        help="pack each tick's LOCAL_POSITION_NED and ATTITUDE for the whole fleet at once (batch, "
                             "the same bytes) or message by message (pymavlink); a signing fleet always goes message "
                             f"by message (default {DEFAULT_CODEC})")
    parser.add_argument("--boot", choices=BOOT_CHOICES, default=DEFAULT_BOOT,
                        help="how the autopilots boot (sitl_sim.boot): short (default), the firmware's order of "
                             "GPS fix, EKF origin, pre-arm bit and armable within about a second; firmware, at the "
                             "times measured on ArduCopter 4.7 SITL (fix 10 s, origin 20 s, armable 42 s) and PX4 "
                             "SIH (armable 4.2 s); instant, ready at the first tick")
    parser.add_argument("--firmware-streams", action="store_true",
                        help="PX4: stream what the personality builds at PX4's own default rates (ATTITUDE and "
                             "GLOBAL_POSITION_INT at the 40 Hz loop rate, LOCAL_POSITION_NED 30 Hz, SYS_STATUS 5 Hz, "
                             "...), about three times the messages of the default set (~50 a second); ArduPilot "
                             "streams only HEARTBEAT unasked either way")
    parser.add_argument("--autopilot", type=_autopilots, default=["px4"],
                        help="px4 or ardupilot, or one per vehicle: px4,ardupilot,px4 (default px4)")
    parser.add_argument("--signing-key", type=signing_key, metavar="KEY",
                        help="MAVLink 2 signing: 64 hex digits, a file holding them (or 32 raw bytes; keeps the key "
                             "out of the process list), or a passphrase (SHA-256, as MAVProxy). The vehicles sign "
                             "everything and ignore unsigned, wrongly signed and replayed packets except heartbeats "
                             "and read-only requests")
    parser.add_argument("--parent-pid", type=_parent_pid, metavar="PID",
                        help="stop (as on SIGTERM) as soon as process PID exits, however it ends: a ground station "
                             "that starts the fleet passes its own, so that a fleet is never left running without it "
                             "(sitl_sim.parent_watch)")
    impair = parser.add_argument_group(
        "link impairment", "applied to every vehicle's UDP link in both directions, seeded so runs repeat; "
        "delays are in sim time, so they mean the same at any --speedup")
    impair.add_argument("--loss", type=probability, default=0.0, metavar="P", help="drop each packet with "
                        "probability P (0.2 or 20%%)")
    impair.add_argument("--latency", type=non_negative("milliseconds"), default=0.0, metavar="MS",
                        help="delay every packet by MS")
    impair.add_argument("--jitter", type=non_negative("milliseconds"), default=0.0, metavar="MS",
                        help="add a uniform ±MS to the delay")
    impair.add_argument("--duplicate", type=probability, default=0.0, metavar="P",
                        help="send a packet twice with probability P")
    impair.add_argument("--reorder", type=probability, default=0.0, metavar="P",
                        help=f"hold a packet back {DEFAULT_REORDER_HOLD_S * 1e3:g} ms more with probability P, "
                             "so later ones overtake it")
    impair.add_argument("--impair-seed", type=int, default=0, metavar="N", help="seed of the impairment (default 0)")
    faults = parser.add_argument_group("faults", "scheduled failures, in seconds of sim time from the fleet's start, "
                                       "or with a + from the vehicle's first arming (2@+60: 60 s after it armed)")
    faults.add_argument("--kill", type=_fault("kill"), action="append", default=[], metavar="SYSID@[+]T",
                        help="at T the vehicle is gone for good: motors off, radio silent (repeatable)")
    faults.add_argument("--outage", type=_fault("outage"), action="append", default=[], metavar="SYSID@[+]T0:T1",
                        help="the vehicle's radio is silent both ways from T0 to T1; it flies on (repeatable)")
    world = parser.add_argument_group(
        "live world", "a scenario's [[traffic]] and live [target] (kind = \"live\"), played in sim time: ADS-B "
        "traffic forwarded by every vehicle's autopilot as ADSB_VEHICLE, a MAVLink sender's GLOBAL_POSITION_INT "
        "or FOLLOW_TARGET from its own system id (sitl_sim.world)")
    world.add_argument("--no-traffic", action="store_true", help="play none of the scenario's [[traffic]]")
    world.add_argument("--no-target", action="store_true",
                       help="do not play the scenario's live target (e.g. python -m sitl_sim.live_target plays it)")
    world.add_argument("--world-start", type=_world_start, default=WORLD_START_UP, metavar=f"{WORLD_START_UP}|S",
                       help=f"when the world's time 0 is (the scenario's formation start): {WORLD_START_UP} (default), "
                            "the first tick at which every vehicle is armed at the scenario's z_d, as after a ground "
                            "station's take-off; or S seconds of sim time from the fleet's start")
    return parser


def _layout(args: argparse.Namespace) -> tuple[np.ndarray, GeoPoint, Scenario | None]:
    """The vehicles' initial positions, the fleet origin, and the scenario they come from (if any)."""
    import numpy as np

    from protocol.frames import GeoPoint
    from sitl_sim.fleet import FleetError

    if args.shard is not None and args.scenario is None:
        raise FleetError("--shard K/M needs --scenario: it serves a slice of the scenario's vehicles")
    if args.scenario is not None:
        from gcs.scenarios.scenario import load_scenario  # the scenario format belongs to the GCS side

        scenario = load_scenario(args.scenario)
        origin = scenario.origin
        pos = np.array(scenario.initial_positions_m, float)
        pos[:, 2] = 0.0  # every vehicle starts on the ground under its initial point
        if args.shard is not None:
            k, m = args.shard
            pos = np.array_split(pos, m)[k]
            if not len(pos):
                raise FleetError(f"--shard {k}/{m}: scenario {scenario.name!r} has only {scenario.vehicle_count} "
                                 "vehicles")
        return pos, args.home or GeoPoint(lat_deg=origin.lat_deg, lon_deg=origin.lon_deg, alt_m=origin.alt_m), scenario
    count = args.count or DEFAULT_COUNT
    cols = math.ceil(math.sqrt(count))
    pos = np.array([[GRID_SPACING_M * (i % cols), GRID_SPACING_M * (i // cols), 0.0] for i in range(count)])
    return pos, args.home or GeoPoint(*DEFAULT_HOME_LAT_LON_ALT), None


def _world(args: argparse.Namespace, scenario: Scenario | None) -> dict[str, object]:
    """The FleetConfig fields of the scenario's live world, as the options leave it."""
    from protocol.track_report import SOURCE_ADSB
    from sitl_sim.fleet import FleetError
    from sitl_sim.traffic import scenario_senders

    if scenario is None:
        return {}
    senders = scenario_senders(scenario, traffic=not args.no_traffic, target=not args.no_target)
    if args.shard is not None and args.shard[0] != 0:
        # Every shard's vehicles forward the ADS-B they hear; a MAVLink sender is one system, so one shard plays it.
        senders = tuple(s for s in senders if s.source == SOURCE_ADSB)
    if not senders:
        return {}
    if args.world_start == WORLD_START_UP:
        if not scenario.planar:
            raise FleetError(f"--world-start {WORLD_START_UP}: scenario {scenario.name!r} is not planar (its "
                             "vehicles take off to no common altitude); give the start in seconds of sim time")
        return {"world": senders, "world_start_s": None, "world_start_altitude_m": scenario.z_d_m}
    return {"world": senders, "world_start_s": args.world_start}


def _record(fleet: SitlFleet, tlog: TlogWriter) -> None:
    """Tap every vehicle's links into ``tlog``: all they receive, and each frame a vehicle sends once
    (a vehicle on UDP and TCP writes every frame to both links)."""
    from sitl_sim.links import LinkGroup

    def received_only(direction: Direction, frame: bytes) -> None:
        if direction == "rx":
            tlog.tap(direction, frame)

    for port in fleet.ports:
        port.link.packet_tap = tlog.tap
    for endpoint in fleet.endpoints:
        if fleet.ports:
            break
        links = endpoint.link.links if isinstance(endpoint.link, LinkGroup) else (endpoint.link,)
        links[0].packet_tap = tlog.tap
        for other in links[1:]:
            other.packet_tap = received_only


async def _serve(config: FleetConfig, tlog: TlogWriter | None, parent_pid: int | None) -> int:
    """Serve the fleet until SIGINT, SIGTERM, SIGHUP (its terminal closed) or the exit of ``parent_pid``."""
    import asyncio
    import signal

    from sitl_sim.fleet import SitlFleet
    from sitl_sim.parent_watch import wait_for_exit

    fleet = SitlFleet(config)
    await fleet.open()
    if tlog is not None:
        _record(fleet, tlog)
    many = len(fleet.endpoints) > 1000 // 4  # a line per vehicle would bury the rest
    for i, endpoint in enumerate(fleet.endpoints):
        if many and endpoint.sysid != config.sysid_base:
            continue
        h = endpoint.home
        tcp = f"tcp {config.bind_host}:{config.tcp_base_port + i} " if config.tcp_base_port is not None else ""
        network = f"network {config.network_of(i)} " if config.network_count > 1 else ""
        print(f"{network}vehicle sysid={endpoint.sysid} {endpoint.autopilot.family} "
              f"udp {config.bind_host}:{endpoint.link.local_address[1]} {tcp}"
              f"home {h.lat_deg:.7f},{h.lon_deg:.7f},{h.alt_m:.2f}", flush=True)
    for k, port in enumerate(fleet.ports):
        print(f"network {k}: {len(port.system_ids)} vehicles (system {port.system_ids[0]}..{port.system_ids[-1]}) "
              f"on udp {config.bind_host}:{port.link.local_address[1]}", flush=True)
    signed = "; MAVLink 2 signing on" if config.signing_key is not None else ""
    if fleet.world is not None:
        start = (f"from {config.world_start_s:g} s" if config.world_start_s is not None else
                 f"from when every vehicle is armed at {config.world_start_altitude_m:g} m")
        signed += (f"; live world {start}: "
                   + ", ".join(f"{s.label} at {s.rate_hz:g} Hz" for s in fleet.world.schedule.senders))
    pace = f"in lock-step (--speedup {config.speedup:g})" if config.lockstep else f"at --speedup {config.speedup:g}"
    print(f"sitl-fleet: {len(fleet.endpoints)} vehicles {pace}{signed}; Ctrl-C stops",
          flush=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        loop.add_signal_handler(sig, stop.set)
    watch = None
    if parent_pid is not None:
        def parent_exited(task: asyncio.Task[None]) -> None:
            if not task.cancelled():
                print(f"sitl-fleet: process {parent_pid} (--parent-pid) exited; stopping", file=sys.stderr, flush=True)
                stop.set()

        watch = loop.create_task(wait_for_exit(parent_pid))
        watch.add_done_callback(parent_exited)
    try:
        await fleet.run(stop)
    finally:
        if watch is not None:
            watch.cancel()
        print(f"sitl-fleet: {fleet.summary()}", file=sys.stderr, flush=True)
        print(f"sitl-fleet: {fleet.input_summary()}", file=sys.stderr, flush=True)
        await fleet.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sitl-fleet``; returns the exit code."""
    args = build_parser().parse_args(argv)
    # The fleet's modules (numba, pymavlink, asyncio) load once the options are good, not for --help.
    import logging

    from protocol import busy_poll
    from protocol.impairment import ImpairmentConfig
    from protocol.tlog import TlogError, TlogWriter
    from sitl_sim.fleet import FleetConfig, FleetError

    logging.basicConfig(level=logging.WARNING, format="sitl-fleet: %(message)s")
    try:
        positions, origin, scenario = _layout(args)
        autopilots = args.autopilot * len(positions) if len(args.autopilot) == 1 else args.autopilot
        config = FleetConfig(initial_positions_m=positions, origin=origin, autopilots=tuple(autopilots),
                             bind_host=args.bind, base_port=args.base_port, tcp_base_port=args.tcp_base_port,
                             shared_port=args.shared_port, sysid_base=args.sysid_base,
                             outs=tuple(args.out),
                             speedup=args.speedup or (math.inf if args.lockstep else DEFAULT_SPEEDUP),
                             lockstep=args.lockstep, lockstep_lead_s=args.lockstep_lead,
                             lockstep_timeout_s=args.lockstep_timeout, physics_hz=args.physics_hz,
                             streams_hz=dict(args.stream) if args.stream else None,
                             impairment=ImpairmentConfig(loss=args.loss, latency_s=args.latency / 1e3,
                                                         jitter_s=args.jitter / 1e3, duplicate=args.duplicate,
                                                         reorder=args.reorder, seed=args.impair_seed),
                             faults=tuple(args.kill + args.outage), signing_key=args.signing_key, boot=args.boot,
                             codec=args.codec,
                             firmware_streams=args.firmware_streams, setpoint_shaping=args.setpoint_shaping,
                             **_world(args, scenario))
        tlog = TlogWriter(args.tlog) if args.tlog is not None else None
        try:
            code = busy_poll.run(_serve(config, tlog, args.parent_pid), busy_poll=args.busy_poll)
        finally:
            if tlog is not None:
                tlog.close()
        if tlog is not None and tlog.error is not None:
            print(f"sitl-fleet: error: {tlog.error}", file=sys.stderr)
            return 1
        return code
    except (FleetError, TlogError, ValueError) as exc:  # ScenarioError and TrafficError are ValueErrors
        print(f"sitl-fleet: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
