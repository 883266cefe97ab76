"""``python -m sitl_sim.live_target``: play a scenario's live target as a separate MAVLink sender.

The target is what a scenario's ``[target] kind = "live"`` names: FOLLOW_TARGET (a phone or
QGroundControl's follow-me) or GLOBAL_POSITION_INT (a tracker, another vehicle), sent from its own
system id at the table's ``rate_hz``, silent in its ``silences_s``, moving as its ``[target.script]``
(:mod:`sitl_sim.traffic`). Its clock is its own: time 0 at its start, running ``--speedup`` times
wall time, and each message's time field (``timestamp``, ``time_boot_ms``) is that clock, as a
sender booted then would stamp it. It sends to every ``--out`` and hears nothing.

It is a process of its own so that a test (or a user) can stop it, or kill it outright, and the
target goes silent as a real one would; ``sitl-fleet --no-target`` keeps the fleet from playing the
same target. Exit status: 0 stopped (SIGINT, SIGTERM, SIGHUP, or ``--duration`` reached), 2 bad usage.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from protocol.cli_types import OneLineParser, positive_float, system_id

DEFAULT_SPEEDUP = 1.0


def _out(text: str) -> str:
    from protocol.connection import parse_connection

    scheme, _, rest = text.partition(":")
    url = f"udpout:{rest}" if scheme == "udp" else text  # as sitl-fleet --out: udp: sends to the address
    try:
        spec = parse_connection(url)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if spec.is_listening:
        raise argparse.ArgumentTypeError(f"{text!r}: the target sends; give udp:HOST:PORT, udpout:HOST:PORT or "
                                         "tcp:HOST:PORT")
    return url


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="python -m sitl_sim.live_target", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter,
                           epilog="exit status: 0 stopped or --duration reached, 2 bad usage or input")
    parser.add_argument("--scenario", required=True, help="scenario NAME or file PATH with a live [target]")
    parser.add_argument("--out", type=_out, action="append", required=True, metavar="URL",
                        help="send to udp:HOST:PORT (or udpout:, tcp:), repeatable")
    parser.add_argument("--speedup", type=positive_float, default=DEFAULT_SPEEDUP,
                        help=f"its clock / wall time (default {DEFAULT_SPEEDUP:g}): the fleet's --speedup")
    parser.add_argument("--sysid", type=system_id, help="send from this system id (default: the scenario's "
                        "[target] system_id, else 200)")
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="stop after S seconds of its clock (default: run until stopped)")
    return parser


async def _play(args: argparse.Namespace, scenario) -> int:
    import asyncio
    import math
    import signal

    from protocol.frames import GeoPoint
    from protocol.link import open_link
    from sitl_sim.traffic import WorldSchedule, scenario_senders
    from sitl_sim.world import sender_component, sender_message

    (sender,) = scenario_senders(scenario, traffic=False, target=True, target_system_id=args.sysid)
    o = scenario.origin
    schedule = WorldSchedule([sender], GeoPoint(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m))
    links = [await open_link(url, source_system=sender.ident, source_component=sender_component(sender.source),
                             name=f"live target to {url}") for url in args.out]
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        loop.add_signal_handler(sig, stop.set)
    print(f"live-target: {sender.label} at {sender.rate_hz:g} Hz to {', '.join(args.out)}, --speedup "
          f"{args.speedup:g}; Ctrl-C stops", flush=True)
    start = loop.time()
    sent = 0
    try:
        while not stop.is_set():
            t_s = (loop.time() - start) * args.speedup
            if args.duration is not None and t_s > args.duration:
                break
            for due in schedule.due(t_s):
                for link in links:
                    link.send(sender_message(link.mav, due.report, origin=schedule.origin))
                sent += 1
            next_s = (math.floor(t_s * sender.rate_hz) + 1) / sender.rate_hz
            try:
                await asyncio.wait_for(stop.wait(), timeout=max(0.0, (next_s - t_s) / args.speedup))
            except TimeoutError:
                pass
    finally:
        for link in links:
            await link.aclose()
        print(f"live-target: sent {sent} reports", file=sys.stderr, flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the live target; returns the exit code."""
    args = build_parser().parse_args(argv)
    import asyncio

    from gcs.scenarios.scenario import ScenarioError, load_scenario  # the scenario format belongs to the GCS side
    from protocol.link import LinkOpenError
    from sitl_sim.traffic import TrafficError

    prog = "live-target"
    try:
        scenario = load_scenario(args.scenario)
        if scenario.live_target is None:
            raise ScenarioError(f"scenario {scenario.name!r} has no live target ([target] kind = \"live\")")
        return asyncio.run(_play(args, scenario))
    except (ScenarioError, TrafficError, LinkOpenError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
