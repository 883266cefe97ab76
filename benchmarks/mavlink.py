"""MAVLink costs: pack and parse per message (pymavlink), a UDP round trip through two links, and
the exchange floor of a lock-step flight.

``python -m benchmarks.mavlink``. Pack: ``Link.send``'s pymavlink ``msg.pack``; parse: the
links' parser (robust parsing, MAVLink 2) on one frame; round trip: a test GCS link sends a
COMMAND_LONG over loopback to a ``udpin`` link that answers it with a COMMAND_ACK from its
``on_message``, as the SITL does, measured until the ACK is decoded (both links in one
event loop, so one process pays for both ends).

Exchange floor: what one period of ``sitl-fleet --lockstep`` + ``gcs run`` costs in messages
alone. Two processes, each with one :mod:`protocol.link` link per vehicle as the real ones
have: the "ground station" sends every vehicle a SET_POSITION_TARGET_LOCAL_NED, the "fleet"
answers when it has all of them with every vehicle's LOCAL_POSITION_NED, and so on, with no
physics, autopilot or formation law in between. Its period, times 20 Hz × 1000 s, is the
wall time below which no paper-seven-continuous run on this design and machine can go. It is
measured twice: with both processes sleeping between datagrams, and with both polling
(``--busy-poll``, :mod:`protocol.busy_poll`), which shows what waking a sleeping core costs.
"""
from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import statistics
import time
import timeit
from collections.abc import Sequence
from multiprocessing.synchronize import Event

from benchmarks.common import Table, run_cli
from gcs.flight.demo import free_udp_base
from protocol import busy_poll
from protocol.dialect import mavlink as M
from protocol.link import Link, open_link

MESSAGES = {
    "HEARTBEAT": M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 217, 393216, 4, 3),
    "ATTITUDE": M.MAVLink_attitude_message(123456, 0.01, -0.02, 1.2, 0.001, 0.002, -0.003),
    "LOCAL_POSITION_NED": M.MAVLink_local_position_ned_message(123456, 12.5, -3.25, -10.0, 0.5, 0.25, -0.1),
    "SYS_STATUS": M.MAVLink_sys_status_message(1, 1, 1, 200, 16000, 1500, 90, 0, 0, 0, 0, 0, 0),
    "SET_POSITION_TARGET_LOCAL_NED": M.MAVLink_set_position_target_local_ned_message(
        123456, 1, 1, M.MAV_FRAME_LOCAL_NED, 3520, 12.5, -3.25, -10.0, 0.5, 0.25, -0.1, 0.01, 0.02, 0.0, 0.0, 0.0),
}


def pack_parse_us(msg: M.MAVLink_message, number: int) -> tuple[float, float]:
    """Median µs to pack ``msg`` and to parse its frame."""
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = msg.pack(mav)
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    pack = statistics.median(timeit.repeat(lambda: msg.pack(mav), number=number, repeat=5)) / number
    parse = statistics.median(timeit.repeat(lambda: parser.parse_buffer(frame), number=number, repeat=5)) / number
    return pack * 1e6, parse * 1e6


async def round_trip_us(count: int) -> float:
    """Median µs from sending a COMMAND_LONG to decoding its COMMAND_ACK, over loopback UDP."""
    vehicle = None

    def answer(msg: M.MAVLink_message) -> None:
        if msg.get_type() == "COMMAND_LONG":
            vehicle.send(M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_ACCEPTED, 0, 0, 255, 190))

    vehicle = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1, on_message=answer)
    port = vehicle.local_address[1]
    gcs = await open_link(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    command = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 33, 0, 0, 0, 0, 0, 0)
    times = []
    try:
        for _ in range(count):
            ack = gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK", timeout_s=1.0)
            start = time.perf_counter()
            gcs.send(command)
            await ack
            times.append(time.perf_counter() - start)
    finally:
        await gcs.aclose()
        await vehicle.aclose()
    return statistics.median(times[count // 10:]) * 1e6


def _setpoint(k: int, system_id: int) -> M.MAVLink_message:
    return M.MAVLink_set_position_target_local_ned_message(k, system_id, 1, M.MAV_FRAME_LOCAL_NED, 3520, 12.5, -3.25,
                                                           -10.0, 0.5, 0.25, -0.1, 0.01, 0.02, 0.0, 0.0, 0.0)


async def _answering_fleet(base_port: int, vehicles: int, ready: Event) -> None:
    """The fleet's end of the exchange floor: one udpin link per vehicle; all setpoints in, all reports out."""
    links: list[Link] = []
    got = [0]

    def on_setpoint(msg: M.MAVLink_message) -> None:
        got[0] += 1
        if got[0] == vehicles:
            got[0] = 0
            for link in links:
                link.send(M.MAVLink_local_position_ned_message(msg.time_boot_ms, 12.5, -3.25, -10.0, 0.5, 0.25, -0.1))

    for i in range(vehicles):
        links.append(await open_link(f"udpin:127.0.0.1:{base_port + i}", source_system=1 + i, source_component=1,
                                     on_message=on_setpoint))
    ready.set()
    await asyncio.sleep(3600.0)  # until the parent terminates this process


def _run_answering_fleet(base_port: int, vehicles: int, ready: Event, poll: bool) -> None:
    busy_poll.run(_answering_fleet(base_port, vehicles, ready), busy_poll=poll)


async def _exchange_periods_s(base_port: int, vehicles: int, periods: int) -> list[float]:
    loop = asyncio.get_running_loop()
    links: list[Link] = []
    got = [0]
    period_done: asyncio.Future[None] = loop.create_future()

    def on_report(msg: M.MAVLink_message) -> None:
        got[0] += 1
        if got[0] == vehicles and not period_done.done():
            period_done.set_result(None)

    for i in range(vehicles):
        links.append(await open_link(f"udpout:127.0.0.1:{base_port + i}", source_system=255, source_component=190,
                                     on_message=on_report))
    times = []
    try:
        for k in range(periods):
            got[0] = 0
            period_done = loop.create_future()
            start = time.perf_counter()
            for i, link in enumerate(links):
                link.send(_setpoint(k, 1 + i))
            await asyncio.wait_for(period_done, timeout=5.0)
            times.append(time.perf_counter() - start)
    finally:
        for link in links:
            await link.aclose()
    return times


def exchange_floor_us(vehicles: int = 7, periods: int = 5000, *, poll: bool = False) -> float:
    """Median µs of one lock-step period's messages alone: ``vehicles`` setpoints out, as many reports back,
    between this process and a child process, both polling their sockets if ``poll`` (see the module
    docstring)."""
    base_port = free_udp_base(vehicles)
    context = multiprocessing.get_context("spawn")
    ready = context.Event()
    child = context.Process(target=_run_answering_fleet, args=(base_port, vehicles, ready, poll), daemon=True)
    child.start()
    try:
        if not ready.wait(60.0):
            raise RuntimeError("the answering process did not bind its ports within 60 s")
        times = busy_poll.run(_exchange_periods_s(base_port, vehicles, periods), busy_poll=poll)
    finally:
        child.terminate()
        child.join(5.0)
    return statistics.median(times[periods // 10:]) * 1e6


def measure(number: int = 20000, round_trips: int = 2000, floor_periods: int = 5000) -> Table:
    table = Table("MAVLink 2 with pymavlink, per message", ["message", "bytes", "pack", "parse"])
    for name, msg in MESSAGES.items():
        pack, parse = pack_parse_us(msg, number)
        frame = msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1))
        table.rows.append([name, str(len(frame)), f"{pack:.1f} µs", f"{parse:.1f} µs"])
    rtt = asyncio.run(round_trip_us(round_trips))
    table.notes.append(f"UDP round trip (COMMAND_LONG → COMMAND_ACK through two asyncio links on 127.0.0.1): "
                       f"{rtt:.0f} µs median of {round_trips}")
    for poll, how in ((False, "sleeping between datagrams"), (True, "both --busy-poll")):
        floor = exchange_floor_us(7, floor_periods, poll=poll)
        table.notes.append(f"lock-step exchange floor, {how} (7 setpoints out, 7 LOCAL_POSITION_NED back, one link "
                           f"per vehicle, two processes, nothing else): {floor:.0f} µs per period median of "
                           f"{floor_periods}, {floor * 1e-6 * 20 * 1000:.1f} s for paper-seven-continuous's 1000 s "
                           "at 20 Hz")
    return table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """This benchmark's options."""
    parser.add_argument("--number", type=int, default=20000, help="calls per timing repeat")
    parser.add_argument("--round-trips", type=int, default=2000)
    parser.add_argument("--floor-periods", type=int, default=5000, help="periods of the exchange floor")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.number, args.round_trips, args.floor_periods)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
