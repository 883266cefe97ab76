"""Fly a scenario's formation over MAVLink (``gcs run``), on simulated or real vehicles.

The flight is :mod:`gcs.flight.run`'s; this module reads the options and reports. Links
default to ``udpout:127.0.0.1:<base port + i>``, what ``sitl-fleet`` serves, each bound to
system id ``--sysid-base + i``; ``--connect`` gives them instead, each carrying one vehicle or
many (``--vehicles`` picks them), and ``--network NAME=URL,...`` groups links into networks of
their own system ids (:mod:`gcs.flight.roster`). Metrics (``--metrics-json``)
have the schema of ``gcs simulate``.

Watching: on a terminal the rich dashboard (:mod:`gcs.display.dashboard`), else a status line
every few seconds; ``--no-dashboard``: neither. ``--tlog PATH`` records every packet of
every link and the formation's ticks (:mod:`gcs.flight.flight_log`), for ``gcs replay`` and
pymavlink's tools; ``--plot DIR`` draws the paper's figures from the metrics (:mod:`gcs.record.plots`).

Signing: ``--signing-key`` (64 hex digits, a key file or a passphrase, as ``sitl-fleet``
takes it) signs everything the ground station sends and accepts only signed packets from
the vehicles.
"""
from __future__ import annotations

import argparse

from gcs.cli.flight import add_flight_arguments, fly_and_report
from gcs.cli.output import FLIGHT_EXIT_STATUS, error
from gcs.defaults import (CODECS, DEFAULT_CODEC, DEFAULT_COMMAND_RETRIES, DEFAULT_HEARTBEAT_TIMEOUT_S, DEFAULT_LOST_AFTER_S,
                          DEFAULT_PX4_TAKEOFF, PX4_TAKEOFF_METHODS)
from protocol.cli_types import count, port, positive_float, system_id
from protocol.defaults import DEFAULT_BASE_PORT, DEFAULT_SPIN_S, DEFAULT_SYSID_BASE, GCS_SYSTEM_ID


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs run``."""
    parser = subparsers.add_parser("run", help="fly a scenario over MAVLink (sitl-fleet or real vehicles)",
                                   description=__doc__.split("\n\n")[0], epilog=FLIGHT_EXIT_STATUS)
    parser.add_argument("scenario", help="packaged scenario name or path of a .toml file")
    links = parser.add_mutually_exclusive_group()
    links.add_argument("--connect", action="extend", nargs="+", metavar="URL",
                       help="the links: one connection string per vehicle, in scenario order, or fewer, each carrying "
                            "several vehicles (a router, a radio, sitl-fleet --shared-port), which fly in ascending "
                            "system id (default: udpout:127.0.0.1:BASE_PORT+i)")
    links.add_argument("--network", action="append", type=_network, metavar="NAME=URL[,URL...]",
                       help="a MAVLink network: these links, with system ids of their own (a fleet past 254 is "
                            "several); vehicles are NAME:SYSID, in ascending (network in the order given, system id) "
                            "(repeatable)")
    parser.add_argument("--vehicles", type=_vehicle_ids, metavar="SYSID,...",
                        help="fly exactly these autopilots, in scenario order: system ids, or NAME:SYSID with "
                             "--network (default: ascending system id); the others heard are left alone")
    parser.add_argument("--target-source", metavar="SOURCE[:SYSID]",
                        help="follow a live target instead of the scenario's: follow-target (FOLLOW_TARGET of SYSID, "
                             "or of the first sender heard) or global-position:SYSID (GLOBAL_POSITION_INT of SYSID)")
    parser.add_argument("--track-link", action="append", default=[], metavar="URL", dest="track_links",
                        help="a link that carries only tracks (FOLLOW_TARGET of a live target, ADSB_VEHICLE, "
                             "GLOBAL_POSITION_INT of other systems), e.g. udpin:0.0.0.0:14570; repeatable. "
                             "The vehicles' own links are always listened to")
    add_flight_arguments(parser)
    parser.add_argument("--base-port", type=port, default=DEFAULT_BASE_PORT,
                        help=f"UDP port of vehicle 0 for the default links (default {DEFAULT_BASE_PORT})")
    parser.add_argument("--sysid-base", type=system_id, default=DEFAULT_SYSID_BASE,
                        help=f"system id of vehicle 0 for the default links (default {DEFAULT_SYSID_BASE})")
    parser.add_argument("--heartbeat-timeout", type=positive_float, default=DEFAULT_HEARTBEAT_TIMEOUT_S,
                        metavar="S", help="the start-up limit: every autopilot heard, ready to fly (GPS fix, EKF origin, "
                        f"position estimate) and armed within S s of the start (default {DEFAULT_HEARTBEAT_TIMEOUT_S:g})")
    parser.add_argument("--gcs-sysid", type=system_id, default=GCS_SYSTEM_ID, metavar="SYSID",
                        help=f"the ground station's own system id (default {GCS_SYSTEM_ID})")
    parser.add_argument("--leader", type=_vehicle_id, metavar="SYSID",
                        help="system id (or NAME:SYSID) of the leader (default: the scenario's)")
    parser.add_argument("--lost-after", type=positive_float, default=DEFAULT_LOST_AFTER_S, metavar="S",
                        help="a vehicle unheard this long (vehicle time) is lost: out of the formation until it is "
                             f"heard again; a lost leader hands the lead on (default {DEFAULT_LOST_AFTER_S:g} s)")
    parser.add_argument("--command-retries", type=count, default=DEFAULT_COMMAND_RETRIES, metavar="N",
                        help=f"resend a command this many times without an ACK (default {DEFAULT_COMMAND_RETRIES})")
    parser.add_argument("--px4-takeoff", choices=PX4_TAKEOFF_METHODS, default=DEFAULT_PX4_TAKEOFF,
                        help=f"PX4: climb in OFFBOARD, or AUTO.TAKEOFF then OFFBOARD (default {DEFAULT_PX4_TAKEOFF})")
    parser.add_argument("--codec", choices=CODECS, default=DEFAULT_CODEC,
                        help="how the fleet's LOCAL_POSITION_NED, ATTITUDE and SET_POSITION_TARGET_LOCAL_NED are framed: "
                             "batch (a pass's reports decoded and a tick's setpoints packed for the whole fleet at once, "
                             "the bytes pymavlink gives) or pymavlink (one message at a time); signed links always "
                             f"take pymavlink (default {DEFAULT_CODEC})")
    parser.add_argument("--busy-poll", action="store_true",
                        help=f"poll the links for up to {DEFAULT_SPIN_S * 1000:g} ms before sleeping in each wait "
                             "(a core kept busy): the lowest latency to a sitl-fleet --lockstep --busy-poll on the "
                             "same machine")
    parser.set_defaults(handler=_run)


def _network(text: str) -> tuple[str, tuple[str, ...]]:
    name, _, urls = text.partition("=")
    if not name.strip() or ":" in name or not urls.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=URL[,URL...] (a name without ':'), got {text!r}")
    return name.strip(), tuple(url.strip() for url in urls.split(","))


def _vehicle_ids(text: str):
    from gcs.flight.roster import parse_vehicle_ids

    try:
        return parse_vehicle_ids(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--vehicles: ")) from None


def _vehicle_id(text: str):
    ids = _vehicle_ids(text)
    if len(ids) != 1:
        raise argparse.ArgumentTypeError(f"expected one SYSID or NAME:SYSID, got {text!r}")
    return ids[0]


def _run(args: argparse.Namespace) -> int:
    from gcs.flight.run import RunConfig, default_urls, run_flight, with_live_target
    from gcs.scenarios.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        if args.target_source is not None:
            scenario = with_live_target(scenario, args.target_source)
        n = scenario.vehicle_count
        networks = None
        expected = None
        if args.network:
            names = [name for name, _ in args.network]
            if len(set(names)) != len(names):
                raise ValueError(f"--network {names}: a network is named twice")
            urls = tuple(url for _, group in args.network for url in group)
            networks = tuple(name for name, group in args.network for _ in group)
        elif args.connect:
            urls = tuple(args.connect)
        else:
            urls = default_urls(n, base_port=args.base_port)
            expected = tuple(args.sysid_base + i for i in range(n))
            if expected[-1] > 254:
                raise ValueError(f"--sysid-base {args.sysid_base}: system ids up to {expected[-1]} exceed 254")
        if len(urls) > n:
            raise ValueError(f"scenario {scenario.name!r} has {n} vehicles but --connect gave {len(urls)} URLs")
        vehicle_ids = args.vehicles
        if vehicle_ids is not None and len(vehicle_ids) != n:
            raise ValueError(f"scenario {scenario.name!r} has {n} vehicles but --vehicles names {len(vehicle_ids)}")
        if vehicle_ids is not None:
            known = set(networks or [""])
            unknown = [f"{net}:{sysid}" for net, sysid in vehicle_ids if net not in known]
            if unknown:
                raise ValueError(f"--vehicles {', '.join(unknown)}: no such network"
                                 + (f" (--network gives {', '.join(sorted(known))})" if networks else
                                    "; NAME:SYSID needs --network NAME=..."))
            expected = None
        leader_network, leader = (None, None) if args.leader is None else args.leader
        config = RunConfig(urls=urls, networks=networks, vehicle_ids=vehicle_ids, expected_system_ids=expected,
                           duration_s=args.duration, signing_key=args.signing_key,
                           rate_hz=args.rate_hz, heartbeat_timeout_s=args.heartbeat_timeout,
                           gcs_system_id=args.gcs_sysid, leader_system_id=leader,
                           leader_network=leader_network or None, px4_takeoff=args.px4_takeoff,
                           lost_after_s=args.lost_after, command_retries=args.command_retries,
                           busy_poll=args.busy_poll, setpoints=args.setpoints, track_urls=tuple(args.track_links),
                           codec=args.codec)
    except (ScenarioError, ValueError) as exc:
        return error("gcs run", exc)
    return fly_and_report("gcs run", scenario,
                          lambda display, log: run_flight(scenario, config, display=display, log=log), args,
                          gcs_system_id=args.gcs_sysid)
