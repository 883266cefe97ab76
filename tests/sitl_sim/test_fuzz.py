"""Hostile input to the SITL vehicles (issue #7, item 5): garbage, broken frames, absurd requests.

The packets come from :class:`tests.fuzz_packets.PacketFuzzer`, seeded: ``FUZZ_SEED=N`` in
the environment tries another seed, and every failure names the seed it ran with. None of
them asks a vehicle for a change it should honour, so after them every vehicle must be as
before (disarmed, boot mode, on the ground at home, parameters and stream rates as they
were), every one addressed to it must have had its answer (one COMMAND_ACK per command, a
rejection counted per setpoint) and the link's counters must account for every datagram.

In-process: a :class:`~sitl_sim.fleet.SitlFleet` (one PX4, one ArduCopter) in the test's
event loop on loopback sockets, ticked by the test between batches. Subprocess (slow): a real
``sitl-fleet``, 100,000 packets, read back through a test GCS and the exit summary.
"""
from __future__ import annotations

import asyncio
import math
import os
import re
import socket
import threading
import time
from collections import Counter, deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.autopilot_family import MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
from protocol.dialect import mavlink as M
from protocol.frames import GeoPoint
from protocol.link import open_link
from protocol.modes import copter_mode_number, px4_custom_mode, px4_mode_from_command
from protocol.param_protocol import ParamEncoding, fetch_all_params
from sitl_sim.autopilot import make_autopilot
from sitl_sim.endpoint import VehicleEndpoint
from sitl_sim.telemetry import FleetTelemetry
from sitl_sim.fleet import FleetConfig, SitlFleet
from tests.fleet_process import GcsClient, free_udp_base, sim_sleep, sitl_fleet
from tests.fuzz_packets import COMMAND_IDS, SETPOINT_IDS, FuzzTotals, PacketFuzzer

SEED = int(os.environ.get("FUZZ_SEED", "20260107"))
ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
FAMILIES = ("px4", "ardupilot")
BATCH = 50  # datagrams in flight at once: far below a socket's receive buffer
TIMEOUT_S = 10.0
_INPUT_SUMMARY = re.compile(r"received (?P<received>\d+) messages; dropped (?P<dropped>\d+) unparsable, "
                            r"(?P<handler_errors>\d+) handler errors; (?P<rejected>\d+) setpoints rejected")


def _msg_id(frame: bytes) -> int:
    if frame[0] == M.PROTOCOL_MARKER_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


def _vehicle_state(fleet: SitlFleet, index: int) -> dict:
    """Everything a packet could change on a vehicle, in comparable form."""
    ap, endpoint = fleet.autopilots[index], fleet.endpoints[index]
    return {
        "armed": ap.armed, "mode": ap.mode, "behaviour": ap.behaviour, "landed": ap.landed_state,
        "target": ap.target, "last_setpoint_s": ap._last_setpoint_s,
        "params": {name: ap.params[name] for name in ap.params.names()},
        "intervals_s": dict(endpoint.streams.intervals_s),
    }


async def _fuzz_in_process(count: int, seed: int) -> None:
    """``count`` packets in all, half to the PX4 vehicle and half to the ArduCopter one."""
    count //= len(FAMILIES)
    loop = asyncio.get_running_loop()
    loop_errors: list[dict] = []
    loop.set_exception_handler(lambda _loop, context: loop_errors.append(context))
    positions = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    config = FleetConfig(initial_positions_m=positions, origin=ORIGIN, autopilots=FAMILIES,
                         base_port=free_udp_base(len(FAMILIES)))
    fleet = SitlFleet(config)
    await fleet.open()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.bind(("127.0.0.1", 0))
    sender.setblocking(False)
    sent: list[Counter] = [Counter() for _ in FAMILIES]
    for i, link in enumerate(fleet.links):
        link.packet_tap = lambda direction, frame, c=sent[i]: c.update((_msg_id(frame),)) if direction == "tx" else None
    try:
        for _ in range(10):
            fleet.tick()
        before = [_vehicle_state(fleet, i) for i in range(len(FAMILIES))]
        fuzzers = [PacketFuzzer(seed + i, audience="vehicle", system_id=ap.system_id)
                   for i, ap in enumerate(fleet.autopilots)]
        totals = [FuzzTotals() for _ in FAMILIES]
        acks_before = [c[M.MAVLINK_MSG_ID_COMMAND_ACK] for c in sent]
        rx_bytes = [link.stats.rx_bytes for link in fleet.links]
        addresses = [("127.0.0.1", link.local_address[1]) for link in fleet.links]
        for done in range(0, count, BATCH):
            for i, fuzzer in enumerate(fuzzers):
                for packet in fuzzer.packets(min(BATCH, count - done)):
                    sender.sendto(packet.data, addresses[i])
                    totals[i].add(packet)
                    rx_bytes[i] += len(packet.data)
            deadline = time.monotonic() + TIMEOUT_S
            while any(link.stats.rx_bytes < n for link, n in zip(fleet.links, rx_bytes)):
                assert time.monotonic() < deadline, f"seed {seed}: the vehicles stopped reading"
                await asyncio.sleep(0)
            _drain(sender)
            fleet.tick()
        for i, (link, endpoint) in enumerate(zip(fleet.links, fleet.endpoints)):
            why = f"seed {seed}, {FAMILIES[i]}: {fuzzers[i].kinds}"
            stats, total = link.stats, totals[i]
            assert not loop_errors, why
            assert stats.callback_errors == 0, why
            assert stats.rx_packets == total.delivered, why
            assert stats.parse_errors >= total.garbage_datagrams, why
            assert sent[i][M.MAVLINK_MSG_ID_COMMAND_ACK] - acks_before[i] == total.addressed(COMMAND_IDS), why
            assert endpoint.rejected_packets == total.addressed(SETPOINT_IDS), why
            assert _vehicle_state(fleet, i) == before[i], why
            np.testing.assert_allclose(fleet.sim.state[i, 0:3], positions[i], atol=0.05, err_msg=why)
            print(f"{FAMILIES[i]}, seed {seed}: {total.datagrams} datagrams ({total.garbage_datagrams} garbage, "
                  f"{total.delivered} messages); parse errors {stats.parse_errors}, "
                  f"{endpoint.rejected_packets} setpoints rejected, {total.addressed(COMMAND_IDS)} commands ACKed")
        counters = _INPUT_SUMMARY.search(fleet.input_summary()).groupdict()
        assert {k: int(v) for k, v in counters.items()} == {
            "received": sum(t.delivered for t in totals), "dropped": sum(link.stats.parse_errors for link in fleet.links),
            "handler_errors": 0, "rejected": sum(t.addressed(SETPOINT_IDS) for t in totals)}, fleet.input_summary()
        # Still a working vehicle: the streams come at their rates, and it answers and arms.
        streamed = [Counter(c) for c in sent]
        for _ in range(round(1.0 / fleet.dt_s)):  # 1 s of sim time
            fleet.tick()
        beats = [c[M.MAVLINK_MSG_ID_HEARTBEAT] - streamed[i][M.MAVLINK_MSG_ID_HEARTBEAT] for i, c in enumerate(sent)]
        positions_sent = sent[0][M.MAVLINK_MSG_ID_LOCAL_POSITION_NED] - streamed[0][M.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
        assert beats == [1, 1] and positions_sent == 20, f"seed {seed}"
        await _answers_and_arms(fleet, seed)
    finally:
        sender.close()
        await fleet.close()


def _drain(sock: socket.socket) -> None:
    """Throw away what the vehicles sent the fuzzing socket (they learnt it as a peer)."""
    while True:
        try:
            sock.recv(4096)
        except BlockingIOError:
            return


async def _answers_and_arms(fleet: SitlFleet, seed: int) -> None:
    for i, ap in enumerate(fleet.autopilots):
        port = fleet.links[i].local_address[1]
        async with await open_link(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190) as gcs:
            def ack_of(command: int):
                return gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, 2.0)

            value = gcs.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "BS_LAMBDA1", 2.0)
            gcs.send(M.MAVLink_param_request_read_message(ap.system_id, 1, b"BS_LAMBDA1", -1))
            await _ticking(fleet, value)
            arm = ack_of(M.MAV_CMD_COMPONENT_ARM_DISARM)
            gcs.send(M.MAVLink_command_long_message(ap.system_id, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                    1, 0, 0, 0, 0, 0, 0))
            assert (await _ticking(fleet, arm)).result == M.MAV_RESULT_ACCEPTED, f"seed {seed}"
            assert ap.armed
            disarm = ack_of(M.MAV_CMD_COMPONENT_ARM_DISARM)
            gcs.send(M.MAVLink_command_long_message(ap.system_id, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                    0, 0, 0, 0, 0, 0, 0))
            assert (await _ticking(fleet, disarm)).result == M.MAV_RESULT_ACCEPTED, f"seed {seed}"
            assert not ap.armed


async def _ticking(fleet: SitlFleet, future: asyncio.Future):
    """Tick the fleet until ``future`` is done; its result."""
    while not future.done():
        fleet.tick()
        await asyncio.sleep(0.001)
    return future.result()


# ----- one endpoint without sockets: the regressions the fuzzing found -----
class _Link:
    def __init__(self) -> None:
        self.sent: list = []

    def send(self, msg) -> None:
        self.sent.append(msg)


def _endpoint(family: str) -> tuple[VehicleEndpoint, _Link]:
    home = np.zeros(3)
    autopilot = make_autopilot(family, system_id=1, home_enu_m=home)
    telemetry = FleetTelemetry(state=np.zeros((1, 12)), thrust_n=np.zeros(1), home_enu_m=home[None, :], origin=ORIGIN)
    link = _Link()
    return VehicleEndpoint(autopilot=autopilot, link=link, fleet_origin=ORIGIN, clock=lambda: 0.0,
                           read_state=lambda: telemetry.row(0)), link


def _received(msg):
    mav = M.MAVLink(None, srcSystem=255, srcComponent=M.MAV_COMP_ID_MISSIONPLANNER)
    return mav.decode(bytearray(msg.pack(mav)))


@pytest.mark.parametrize("family, params", [  # PX4 reads param2 and param3, ArduCopter param1 and param2
    ("px4", (1, math.inf, 0)), ("px4", (1, 4, -math.inf)), ("px4", (1, math.nan, math.nan)),
    ("ardupilot", (1, math.inf, 0)), ("ardupilot", (-math.inf, 4, 0)), ("ardupilot", (math.nan, math.nan, 0))])
def test_do_set_mode_with_infinite_params_is_denied_not_an_exception(family, params):
    # int(inf) raises OverflowError, which escaped the ValueError handler and reached the link.
    endpoint, link = _endpoint(family)
    endpoint.on_message(_received(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, *params, 0, 0, 0, 0)))
    (ack,) = [m for m in link.sent if m.get_type() == "COMMAND_ACK"]
    assert ack.result == M.MAV_RESULT_DENIED
    assert endpoint.autopilot.mode == endpoint.autopilot.facts.boot_mode
    with pytest.raises(ValueError):
        px4_mode_from_command(math.inf, 0.0)


float32s = st.floats(width=32, allow_nan=True, allow_infinity=True)
commands = st.sampled_from([M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                            M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                            M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                            M.MAV_CMD_GET_HOME_POSITION]) | st.integers(0, 65535)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(FAMILIES), commands, st.lists(float32s, min_size=7, max_size=7), st.booleans(),
       st.integers(-2**31, 2**31 - 1))
def test_any_command_gets_exactly_one_ack_and_no_exception(family, command, params, as_int, x):
    endpoint, link = _endpoint(family)
    if as_int:
        msg = M.MAVLink_command_int_message(1, 1, 0, command, 0, 0, *params[:4], x, x, params[6])
    else:
        msg = M.MAVLink_command_long_message(1, 1, command, 0, *params)
    endpoint.on_message(_received(msg))
    acks = [m for m in link.sent if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == command
    assert acks[0].result in M.enums["MAV_RESULT"] or acks[0].result == MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME


def test_fuzzed_packets_to_in_process_vehicles():
    asyncio.run(_fuzz_in_process(10_000, SEED))


@pytest.mark.slow
def test_100k_fuzzed_packets_to_in_process_vehicles():
    asyncio.run(_fuzz_in_process(100_000, SEED))


# ----- a real sitl-fleet process -----
SPEEDUP = 5
FUZZ_SYSID, FUZZ_COMPID = 250, 190
PROCESS_PACKETS = 100_000


class _StderrReader(threading.Thread):
    """Read a process's stderr as it comes (a full pipe would stall the process)."""

    def __init__(self, stream) -> None:
        super().__init__(daemon=True)
        self.stream = stream
        self.lines: list[str] = []

    def run(self) -> None:
        for line in self.stream:
            self.lines.append(line)


async def _rate_hz(client: GcsClient, kind: str, sim_seconds: float) -> float:
    """How often ``kind`` arrives, per second of the vehicle's own clock."""
    await sim_sleep(client, 0.2)
    first, t0 = len(client.by_type[kind]), client.latest("LOCAL_POSITION_NED").time_boot_ms
    await sim_sleep(client, sim_seconds)
    return (len(client.by_type[kind]) - first) / ((client.latest("LOCAL_POSITION_NED").time_boot_ms - t0) / 1000)


async def _observed(client: GcsClient, family: str) -> dict:
    """What the test GCS sees of the vehicle: parameters, mode, arming, place, stream rates."""
    encoding = ParamEncoding.BYTEWISE if family == "px4" else ParamEncoding.C_CAST
    params = await fetch_all_params(client.link, target_system=client.sysid, target_component=1, encoding=encoding)
    rates = {kind: round(await _rate_hz(client, kind, 3.0)) for kind in ("HEARTBEAT", "LOCAL_POSITION_NED")}
    beat, pos = client.latest("HEARTBEAT"), client.latest("LOCAL_POSITION_NED")
    return {"params": params, "rates_hz": rates, "custom_mode": beat.custom_mode,
            "armed": bool(beat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
            "landed": client.latest("EXTENDED_SYS_STATE").landed_state,
            "at_home": max(abs(pos.x), abs(pos.y), abs(pos.z)) < 0.05}


async def _fuzz_process(base: int, family: str, count: int, seed: int) -> tuple[FuzzTotals, int, int, PacketFuzzer]:
    """Fuzz vehicle 1 of a sitl-fleet at ``base``; (totals, messages it was sent, commands ACKed, fuzzer)."""
    client = await GcsClient.connect(base, sysid=1)
    acks = Counter()
    fuzz = await open_link(f"udpout:127.0.0.1:{base}", source_system=FUZZ_SYSID, source_component=FUZZ_COMPID,
                           on_message=lambda m: acks.update((m.get_type(),)))
    # The vehicle's answers must all arrive while this process is busy making packets.
    fuzz._transport.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    try:
        if family == "ardupilot":  # it streams only HEARTBEAT until asked
            client.link.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 20, 1))
            await client.wait("LOCAL_POSITION_NED")
        before = await _observed(client, family)
        boot_mode = px4_custom_mode("AUTO.LOITER") if family == "px4" else copter_mode_number("STABILIZE")
        assert before["custom_mode"] == boot_mode and not before["armed"] and before["at_home"]
        fuzzer = PacketFuzzer(seed, audience="vehicle", system_id=1)
        totals = FuzzTotals()
        pings = 0

        def ping(stamp: int) -> asyncio.Future:
            nonlocal pings
            reply = fuzz.wait_for(lambda m: m.get_type() == "PING" and m.time_usec == stamp
                                  and m.target_system == FUZZ_SYSID, TIMEOUT_S / 5)
            fuzz.send(M.MAVLink_ping_message(stamp, 0, 0, 0))
            pings += 1
            return reply

        async def settled(stamp: int, reply: asyncio.Future) -> None:
            while True:
                try:
                    await reply
                    return
                except TimeoutError:
                    reply = ping(stamp)

        # The vehicle answers a PING after all that came before it; two batches at most are in
        # flight, so the vehicle works on one while the next is made.
        acks.clear()
        in_flight: deque[tuple[int, asyncio.Future]] = deque()
        for batch, done in enumerate(range(0, count, BATCH)):
            for packet in fuzzer.packets(min(BATCH, count - done)):
                fuzz.send_bytes(packet.data)
                totals.add(packet)
            stamp = 10**15 + batch
            in_flight.append((stamp, ping(stamp)))
            while len(in_flight) > 1:
                await settled(*in_flight.popleft())
        while in_flight:
            await settled(*in_flight.popleft())
        fuzz_acks = acks["COMMAND_ACK"]
        assert (await client.wait("HEARTBEAT", timeout_s=5)) is not None
        after = await _observed(client, family)
        assert after == before, f"seed {seed}: {fuzzer.kinds}"
        # It still answers, and arms and disarms on request.
        value = client.wait("PARAM_VALUE", lambda m: m.param_id == "BS_LAMBDA1")
        client.link.send(M.MAVLink_param_request_read_message(1, 1, b"BS_LAMBDA1", -1))
        assert (await value).param_value == pytest.approx(before["params"]["BS_LAMBDA1"])
        assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
        await client.wait("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert (await client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)).result == M.MAV_RESULT_ACCEPTED
        await client.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        return totals, totals.delivered + pings + client.link.stats.tx_packets, fuzz_acks, fuzzer
    finally:
        await fuzz.aclose()
        await client.close()


@pytest.mark.slow
@pytest.mark.parametrize("family", FAMILIES)
def test_100k_fuzzed_packets_to_a_sitl_fleet_process(family):
    with sitl_fleet("--speedup", str(SPEEDUP), "--autopilot", family, count=1) as (proc, base):
        stderr = _StderrReader(proc.stderr)
        stderr.start()
        totals, sent, fuzz_acks, fuzzer = asyncio.run(_fuzz_process(base, family, PROCESS_PACKETS, SEED))
        assert proc.poll() is None, "sitl-fleet died"
        proc.terminate()
        proc.wait(10)
        stderr.join(5)
    text = "".join(stderr.lines)
    why = f"seed {SEED}, {family}: {fuzzer.kinds}\n{text[-2000:]}"
    assert "Traceback" not in text and "RuntimeWarning" not in text, why
    counters = {k: int(v) for k, v in _INPUT_SUMMARY.search(text).groupdict().items()}
    assert counters["handler_errors"] == 0, why
    # Nothing lost on the way (the sender waits for each batch), so the counters add up exactly.
    assert counters["received"] == sent, why
    assert counters["dropped"] >= totals.garbage_datagrams, why
    assert counters["rejected"] == totals.addressed(SETPOINT_IDS), why
    assert fuzz_acks == totals.addressed(COMMAND_IDS), why
    print(f"{family} process, seed {SEED}: {totals.datagrams} datagrams ({totals.garbage_datagrams} garbage, "
          f"{totals.delivered} messages), counters {counters}, {fuzz_acks} ACKs")
