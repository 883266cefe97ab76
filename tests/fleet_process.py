"""Start ``sitl-fleet`` as a real subprocess on free loopback ports, and talk to it."""
from __future__ import annotations

import asyncio
import contextlib
import subprocess
import sys
from collections import defaultdict

from benchmarks.common import reap
from gcs.flight.demo import free_udp_base
from protocol.defaults import GCS_SYSTEM_ID
from protocol.dialect import mavlink
from protocol.link import Link, open_link
from protocol.signing import SigningConfig

# Wall time a gcs subprocess gets for a short test flight (a loaded two-core machine).
GCS_RUN_TIMEOUT_S = 120.0


@contextlib.contextmanager
def sitl_fleet(*args: str, count: int):
    """Run ``python -m sitl_sim --base-port B ARGS``; yields (process, base port). Always reaped."""
    base = free_udp_base(count)
    proc = subprocess.Popen([sys.executable, "-m", "sitl_sim", "--base-port", str(base), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(count):
            line = proc.stdout.readline()
            if not line:
                raise RuntimeError(f"sitl-fleet failed to start: {proc.stderr.read()}")
        proc.stdout.readline()
        yield proc, base
    finally:
        reap(proc)


GCS_HEARTBEAT = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


class GcsClient:
    """A test ground station on one vehicle's port, logging every message it receives.

    It answers every autopilot HEARTBEAT with its own (unless ``answer_heartbeats`` is False),
    so it is heard once a second of the vehicle's time at any speed-up (ArduCopter's GCS
    failsafe counts that time).
    """

    def __init__(self, link: Link, sysid: int) -> None:
        self.link = link
        self.sysid = sysid
        self.log: list = []
        self.answer_heartbeats = True
        self.by_type: dict[str, list] = defaultdict(list)

    @classmethod
    async def connect(cls, port: int, sysid: int, *, signing: SigningConfig | None = None) -> GcsClient:
        client_box: list[GcsClient] = []

        def record(msg) -> None:
            client_box[0]._record(msg)

        link = await open_link(f"udpout:127.0.0.1:{port}", source_system=GCS_SYSTEM_ID,
                               source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER, on_message=record,
                               signing=signing)
        client = cls(link, sysid)
        client_box.append(client)
        link.send(GCS_HEARTBEAT)
        await client.wait("HEARTBEAT", timeout_s=5)
        return client

    def _record(self, msg) -> None:
        self.log.append(msg)
        self.by_type[msg.get_type()].append(msg)
        if self.answer_heartbeats and msg.get_type() == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            self.link.send(GCS_HEARTBEAT)

    def latest(self, kind: str):
        return self.by_type[kind][-1] if self.by_type[kind] else None

    async def wait(self, kind: str, predicate=lambda m: True, timeout_s: float = 5.0):
        return await self.link.wait_for(lambda m: m.get_type() == kind and predicate(m), timeout_s)

    async def command(self, command: int, *params: float, timeout_s: float = 3.0):
        """Send one COMMAND_LONG (no retries) and return its single ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        ack = self.link.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, timeout_s)
        self.link.send(mavlink.MAVLink_command_long_message(self.sysid, 1, command, 0, *p))
        return await ack

    def statustexts(self) -> list[str]:
        return [m.text for m in self.by_type["STATUSTEXT"]]

    async def close(self) -> None:
        await self.link.aclose()


async def sim_sleep(client: GcsClient, seconds: float) -> None:
    """Wait until the vehicle's own clock (time_boot_ms) has advanced by ``seconds``."""
    await client.wait("LOCAL_POSITION_NED")
    start = _boot_ms(client)
    while _boot_ms(client) - start < seconds * 1000:
        await asyncio.sleep(0.01)


def _boot_ms(client: GcsClient) -> int:
    for kind in ("LOCAL_POSITION_NED", "ATTITUDE", "SYSTEM_TIME"):
        msg = client.latest(kind)
        if msg is not None:
            return msg.time_boot_ms
    return 0
