"""The polling event loop of ``--busy-poll``: asyncio's semantics, a datagram seen at once, and no
core burnt once the poll budget of a wait is spent."""
from __future__ import annotations

import asyncio
import selectors
import socket
import time

import pytest

from protocol import busy_poll
from protocol.busy_poll import BusyPollSelector
from protocol.dialect import mavlink as M
from protocol.link import open_link


def test_a_datagram_is_returned_by_the_poll_and_an_idle_wait_sleeps_after_the_budget():
    with BusyPollSelector(spin_s=0.005) as selector, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as receiver, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        receiver.bind(("127.0.0.1", 0))
        receiver.setblocking(False)
        selector.register(receiver, selectors.EVENT_READ)
        assert selector.select(0) == []
        sender.sendto(b"x", receiver.getsockname())
        ready = selector.select(1.0)
        assert [key.fileobj for key, _ in ready] == [receiver]
        receiver.recv(16)
        wall0, cpu0 = time.monotonic(), time.process_time()
        assert selector.select(0.3) == []
        wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
        assert wall >= 0.3 - 1e-3  # the whole timeout, as asyncio's selector waits it
        assert cpu < 0.1  # polled 5 ms, slept the rest: an idle process does not keep a core


def test_a_spin_budget_must_be_positive():
    with pytest.raises(ValueError, match="spin_s"):
        BusyPollSelector(spin_s=0.0)


def test_links_timers_and_cancellation_work_on_the_polling_loop():
    async def body() -> tuple[str, float, bool]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop._selector, BusyPollSelector)  # type: ignore[attr-defined]

        def answer(msg: M.MAVLink_message) -> None:
            if msg.get_type() == "COMMAND_LONG":
                vehicle.send(M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_ACCEPTED, 0, 0, 255, 190))

        vehicle = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1, on_message=answer)
        gcs = await open_link(f"udpout:127.0.0.1:{vehicle.local_address[1]}", source_system=255,
                              source_component=190)
        try:
            ack = gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK", timeout_s=2.0)
            gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 33, 0, 0, 0, 0, 0, 0))
            reply = await ack
            start = time.monotonic()
            await asyncio.sleep(0.05)
            slept = time.monotonic() - start
            waiting = asyncio.ensure_future(asyncio.sleep(10.0))
            loop.call_later(0.02, waiting.cancel)
            try:
                await waiting
            except asyncio.CancelledError:
                pass
            return reply.get_type(), slept, waiting.cancelled()
        finally:
            await gcs.aclose()
            await vehicle.aclose()

    kind, slept, cancelled = busy_poll.run(body(), busy_poll=True)
    assert kind == "COMMAND_ACK"
    assert slept >= 0.05 - 1e-3
    assert cancelled


def test_without_busy_poll_the_loop_is_asyncios_default():
    async def selector_type() -> type:
        return type(asyncio.get_running_loop()._selector)  # type: ignore[attr-defined]

    assert busy_poll.run(selector_type(), busy_poll=False) is selectors.DefaultSelector
