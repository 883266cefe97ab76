"""MAVLink costs: pack and parse per message (pymavlink, and the batch path against it), a UDP
round trip through two links, and the exchange floor of a lock-step flight.

``python -m benchmarks.mavlink``. Pack: ``Link.send``'s pymavlink ``msg.pack``; parse: the
links' parser (robust parsing, MAVLink 2) on one frame. Batch path: for each message
:mod:`protocol.batch_codec` serves, one tick's frames for N senders (N = 250 and 1000, one
codec per vehicle, unsigned) packed by ``pack_frames`` from an (N, F) array and read back by
``unpack_frames``, against pymavlink doing the same one message at a time (build the message
from the row's values, ``msg.pack``, the sequence increment; ``parse_buffer`` frame by frame),
as CPU µs per message (``time.process_time``, so other load on the machine counts less),
medians over repeats with the two paths taking turns, checked to give the same bytes first;
a note gives the same for signing senders. Round trip: a test GCS link sends a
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
from collections.abc import Callable, Sequence
from multiprocessing.synchronize import Event

import numpy as np

from benchmarks.common import Table, run_cli
from gcs.flight.demo import free_udp_base
from protocol import batch_codec, busy_poll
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


BATCH_SIZES = (250, 1000)
TIMING_REPEATS = 9
_BENCH_KEY = bytes(range(32))


def _batch_rows(msg_class: batch_codec.MessageClass, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, F) rows like a fleet's tick: :data:`MESSAGES`'s values, floats scattered around them
    (m, m/s, rad), every vehicle its own ``time_boot_ms`` and target system."""
    template = MESSAGES[msg_class.msgname]
    rows = np.tile([float(getattr(template, name)) for name in msg_class.fieldnames], (n, 1))
    floats = [k for k, kind in enumerate(msg_class.fieldtypes) if kind == "float"]
    rows[:, floats] += rng.normal(0.0, 10.0, size=(n, len(floats)))
    rows[:, msg_class.fieldnames.index("time_boot_ms")] += np.arange(n)
    if "target_system" in msg_class.fieldnames:
        rows[:, msg_class.fieldnames.index("target_system")] = 1 + np.arange(n) % 250
    return rows


def _senders(n: int, *, signed: bool) -> list[M.MAVLink]:
    """One codec per vehicle, as each vehicle's link has."""
    senders = [M.MAVLink(None, srcSystem=1 + k % 250, srcComponent=1) for k in range(n)]
    if signed:
        for k, mav in enumerate(senders):
            mav.signing.secret_key, mav.signing.link_id, mav.signing.timestamp = _BENCH_KEY, k % 256, 1_000_000
            mav.signing.sign_outgoing = True
    return senders


def _pymavlink_pack(msg_class: batch_codec.MessageClass, senders: Sequence[M.MAVLink],
                    rows: Sequence[Sequence[float | int]]) -> list[bytes]:
    """What ``Link.send`` does for each vehicle in turn: build the message, pack, advance seq."""
    frames = []
    for mav, row in zip(senders, rows):
        frames.append(msg_class(*row).pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
    return frames


def _cpu_us_per_message(old: Callable[[], object], new: Callable[[], object], calls: int,
                        n: int) -> tuple[float, float]:
    """CPU µs per message of ``old`` and ``new`` (n messages a call): medians over
    :data:`TIMING_REPEATS` repeats of ``calls`` calls, the two paths taking turns repeat by repeat
    so that a change in the machine's load weighs on both."""
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(TIMING_REPEATS):
        for call, out in ((old, times[0]), (new, times[1])):
            out.append(timeit.timeit(call, number=calls, timer=time.process_time))
    old_us, new_us = (statistics.median(t) / (calls * n) * 1e6 for t in times)
    return old_us, new_us


def batch_us(msg_class: batch_codec.MessageClass, n: int, number: int, *,
             signed: bool = False) -> tuple[float, float, float, float]:
    """CPU µs per message: pymavlink pack, batch pack, pymavlink parse, batch parse, for a tick of ``n`` frames.

    ``number`` is the budget of messages per timing repeat (as for :func:`pack_parse_us`);
    each repeat times ``max(1, number // n)`` whole ticks.
    """
    rows = _batch_rows(msg_class, n, np.random.default_rng(19))
    integer = [kind not in ("float", "double") for kind in msg_class.fieldtypes]
    rows_py = [tuple(int(v) if is_int else v for v, is_int in zip(row, integer)) for row in rows.tolist()]
    pymavlink_senders, batch_senders = _senders(n, signed=signed), _senders(n, signed=signed)
    frames = _pymavlink_pack(msg_class, pymavlink_senders, rows_py)
    if batch_codec.pack_frames(msg_class, batch_senders, rows) != frames:
        raise RuntimeError(f"{msg_class.msgname}: the batch path's frames differ from pymavlink's")
    calls = max(1, number // n)
    pack_old, pack_new = _cpu_us_per_message(lambda: _pymavlink_pack(msg_class, pymavlink_senders, rows_py),
                                             lambda: batch_codec.pack_frames(msg_class, batch_senders, rows), calls, n)
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    parse_old, parse_new = _cpu_us_per_message(lambda: [parser.parse_buffer(frame) for frame in frames],
                                               lambda: batch_codec.unpack_frames(msg_class, frames), calls, n)
    return pack_old, pack_new, parse_old, parse_new


def measure_batch(number: int = 20000, sizes: Sequence[int] = BATCH_SIZES) -> Table:
    """The batch path against pymavlink for each message it serves, at each tick size."""
    table = Table("MAVLink 2 batch path (protocol.batch_codec) against pymavlink, CPU per message",
                  ["message", "N", "pymavlink pack", "batch pack", "pack ratio", "pymavlink parse", "batch parse",
                   "parse ratio"])
    for msg_class in batch_codec.BATCH_MESSAGES:
        for n in sizes:
            pack_old, pack_new, parse_old, parse_new = batch_us(msg_class, n, number)
            table.rows.append([msg_class.msgname, str(n), f"{pack_old:.2f} µs", f"{pack_new:.2f} µs",
                               f"{pack_old / pack_new:.1f}×", f"{parse_old:.2f} µs", f"{parse_new:.2f} µs",
                               f"{parse_old / parse_new:.1f}×"])
    n = sizes[0]
    msg_class = M.MAVLink_local_position_ned_message
    pack_old, pack_new, _, _ = batch_us(msg_class, n, number, signed=True)
    table.notes.append(f"signing senders ({msg_class.msgname}, N = {n}): pymavlink pack {pack_old:.2f} µs, batch pack "
                       f"{pack_new:.2f} µs ({pack_old / pack_new:.1f}×); signed frames are pymavlink's to parse")
    table.notes.append(f"CPU time (time.process_time), median of {TIMING_REPEATS} repeats of max(1, {number} // N) "
                       "ticks, the two paths taking turns; pymavlink builds each message from the row's values "
                       "(Python numbers), the batch path takes the (N, F) float64 array; the same bytes checked before "
                       "timing")
    return table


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
    parser.add_argument("--number", type=int, default=20000, help="calls (batch path: messages) per timing repeat")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=list(BATCH_SIZES),
                        help="frames per batch call (vehicles in a tick)")
    parser.add_argument("--round-trips", type=int, default=2000)
    parser.add_argument("--floor-periods", type=int, default=5000, help="periods of the exchange floor")


def tables(args: argparse.Namespace) -> list[Table]:
    """Measure with the parsed options."""
    return [measure(args.number, args.round_trips, args.floor_periods), measure_batch(args.number, args.batch_sizes)]


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli(__doc__.splitlines()[0], add_arguments, tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
