"""MAVLink costs: pack and parse per message (pymavlink), and a UDP round trip through two links.

``python -m benchmarks.mavlink``. Pack: ``Link.send``'s pymavlink ``msg.pack``; parse: the
links' parser (robust parsing, MAVLink 2) on one frame; round trip: a test GCS link sends a
COMMAND_LONG over loopback to a ``udpin`` link that answers it with a COMMAND_ACK from its
``on_message``, as the SITL does, measured until the ACK is decoded (both links in one
event loop, so one process pays for both ends).
"""
from __future__ import annotations

import argparse
import asyncio
import statistics
import time
import timeit
from collections.abc import Sequence

from benchmarks.common import Table, run_cli
from protocol.dialect import mavlink as M
from protocol.link import open_link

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


def measure(number: int = 20000, round_trips: int = 2000) -> Table:
    table = Table("MAVLink 2 with pymavlink, per message", ["message", "bytes", "pack", "parse"])
    for name, msg in MESSAGES.items():
        pack, parse = pack_parse_us(msg, number)
        frame = msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1))
        table.rows.append([name, str(len(frame)), f"{pack:.1f} µs", f"{parse:.1f} µs"])
    rtt = asyncio.run(round_trip_us(round_trips))
    table.notes.append(f"UDP round trip (COMMAND_LONG → COMMAND_ACK through two asyncio links on 127.0.0.1): "
                       f"{rtt:.0f} µs median of {round_trips}")
    return table


def main(argv: Sequence[str] | None = None) -> int:
    def arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--number", type=int, default=20000, help="calls per timing repeat")
        parser.add_argument("--round-trips", type=int, default=2000)
    return run_cli(__doc__.splitlines()[0], arguments, lambda a: [measure(a.number, a.round_trips)], argv)


if __name__ == "__main__":
    raise SystemExit(main())
