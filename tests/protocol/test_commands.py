import asyncio
from collections.abc import Callable

import pytest

from protocol.commands import (
    CommandFailed,
    CommandResult,
    CommandTimeout,
    command_name,
    request_message,
    send_command,
    set_message_interval,
)
from protocol.dialect import mavlink
from protocol.link import Link
from tests.protocol.helpers import VEHICLE_COMPONENT, VEHICLE_SYSTEM, OpenLink, link_pool

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS
FAST_S = 0.1  # per-attempt timeout in these tests


class FakeVehicle:
    """A second real link that answers commands as ``behaviour`` says."""

    def __init__(self, behaviour: Callable[["FakeVehicle", mavlink.MAVLink_message], None]) -> None:
        self.behaviour = behaviour
        self.commands: list[mavlink.MAVLink_message] = []
        self.link: Link | None = None

    def on_message(self, msg: mavlink.MAVLink_message) -> None:
        if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.append(msg)
            self.behaviour(self, msg)

    def ack(self, msg: mavlink.MAVLink_message, result: int, progress: int = 0, **targets: int) -> None:
        assert self.link is not None
        self.link.send(
            mavlink.MAVLink_command_ack_message(
                msg.command,
                result,
                progress,
                123,
                targets.get("target_system", msg.get_srcSystem()),
                targets.get("target_component", msg.get_srcComponent()),
            )
        )

    @property
    def confirmations(self) -> list[int]:
        return [msg.confirmation for msg in self.commands]


Behaviour = Callable[[FakeVehicle, mavlink.MAVLink_message], None]


async def start(open_: OpenLink, behaviour: Behaviour) -> tuple[FakeVehicle, Link]:
    vehicle = FakeVehicle(behaviour)
    vehicle.link = await open_(
        "udpin:127.0.0.1:0",
        source_system=VEHICLE_SYSTEM,
        source_component=VEHICLE_COMPONENT,
        on_message=vehicle.on_message,
    )
    gcs = await open_(f"udpout:127.0.0.1:{vehicle.link.local_address[1]}")
    return vehicle, gcs


def arm(gcs: Link, **kwargs: float) -> "asyncio.Future[CommandResult]":
    options = dict(target_system=VEHICLE_SYSTEM, target_component=VEHICLE_COMPONENT, timeout_s=FAST_S) | kwargs
    return asyncio.ensure_future(send_command(gcs, command=ARM, params=(1.0,), **options))  # type: ignore[arg-type]


async def test_accepted_at_once() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await start(open_, lambda v, msg: v.ack(msg, ACCEPTED))
        result = await arm(gcs)
        assert result == CommandResult(command=ARM, result=ACCEPTED, progress=0, result_param2=123)
        assert result.accepted
        assert vehicle.confirmations == [0]
        assert vehicle.commands[0].param1 == 1.0
        assert vehicle.commands[0].target_system == VEHICLE_SYSTEM


async def test_answered_on_the_second_attempt_with_confirmation_1() -> None:
    def second_time(v: FakeVehicle, msg: mavlink.MAVLink_message) -> None:
        if len(v.commands) == 2:
            v.ack(msg, ACCEPTED)

    async with link_pool() as open_:
        vehicle, gcs = await start(open_, second_time)
        result = await arm(gcs)
        assert result.accepted
        assert vehicle.confirmations == [0, 1]


async def test_in_progress_then_accepted_waits_past_the_attempt_timeout() -> None:
    def slow(v: FakeVehicle, msg: mavlink.MAVLink_message) -> None:
        v.ack(msg, IN_PROGRESS, progress=10)
        loop = asyncio.get_running_loop()
        loop.call_later(0.5 * FAST_S, v.ack, msg, IN_PROGRESS, 60)
        loop.call_later(3 * FAST_S, v.ack, msg, ACCEPTED, 100)

    async with link_pool() as open_:
        vehicle, gcs = await start(open_, slow)
        loop = asyncio.get_running_loop()
        start_s = loop.time()
        result = await arm(gcs)
        assert loop.time() - start_s >= 3 * FAST_S
        assert (result.result, result.progress) == (ACCEPTED, 100)
        assert vehicle.confirmations == [0]  # no resend while in progress


async def test_in_progress_without_a_final_ack_times_out() -> None:
    async with link_pool() as open_:
        _, gcs = await start(open_, lambda v, msg: v.ack(msg, IN_PROGRESS, progress=42))
        with pytest.raises(CommandTimeout, match=r"in progress \(42%\)"):
            await arm(gcs, in_progress_timeout_s=0.15)


async def test_no_answer_raises_command_timeout_after_all_retries() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await start(open_, lambda v, msg: None)
        with pytest.raises(CommandTimeout) as info:
            await arm(gcs, retries=2)
        assert vehicle.confirmations == [0, 1, 2]
        assert "MAV_CMD_COMPONENT_ARM_DISARM" in str(info.value)
        assert f"{VEHICLE_SYSTEM}/{VEHICLE_COMPONENT}" in str(info.value)
        assert (info.value.command, info.value.target_system) == (ARM, VEHICLE_SYSTEM)
        assert isinstance(info.value, TimeoutError)


async def test_acks_for_another_gcs_or_command_are_ignored() -> None:
    def misdirected(v: FakeVehicle, msg: mavlink.MAVLink_message) -> None:
        v.ack(msg, ACCEPTED, target_system=77)  # addressed to some other GCS
        assert v.link is not None
        v.link.send(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_NAV_TAKEOFF, ACCEPTED, 0, 0, 0, 0))

    async with link_pool() as open_:
        _, gcs = await start(open_, misdirected)
        with pytest.raises(CommandTimeout):
            await arm(gcs, retries=1)


async def test_acks_without_target_fields_match() -> None:
    async with link_pool() as open_:
        _, gcs = await start(open_, lambda v, msg: v.ack(msg, ACCEPTED, target_system=0, target_component=0))
        assert (await arm(gcs)).accepted


async def test_acks_from_another_system_are_ignored() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await start(open_, lambda v, msg: v.ack(msg, ACCEPTED))
        with pytest.raises(CommandTimeout):
            await arm(gcs, target_system=VEHICLE_SYSTEM + 1, retries=0)
        assert len(vehicle.commands) == 1


async def test_rejection_is_returned_not_raised() -> None:
    async with link_pool() as open_:
        _, gcs = await start(open_, lambda v, msg: v.ack(msg, mavlink.MAV_RESULT_TEMPORARILY_REJECTED))
        result = await arm(gcs)
        assert not result.accepted
        assert str(result) == "MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_TEMPORARILY_REJECTED"


async def test_command_int_carries_frame_and_scaled_integers() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await start(open_, lambda v, msg: v.ack(msg, ACCEPTED))
        result = await send_command(
            gcs,
            target_system=VEHICLE_SYSTEM,
            target_component=VEHICLE_COMPONENT,
            command=mavlink.MAV_CMD_DO_REPOSITION,
            params=(-1.0, 1.0, 0.0, 0.0, 473977000, 85456000, 30.0),
            use_int=True,
            frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            timeout_s=FAST_S,
        )
        assert result.accepted
        (msg,) = vehicle.commands
        assert msg.get_type() == "COMMAND_INT"
        assert (msg.x, msg.y, msg.z) == (473977000, 85456000, 30.0)
        assert msg.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        with pytest.raises(ValueError, match="int32"):
            await send_command(
                gcs, target_system=1, target_component=1, command=mavlink.MAV_CMD_DO_REPOSITION,
                params=(0, 0, 0, 0, 47.3977, 2.0**40, 0), use_int=True,
            )  # fmt: skip


async def test_too_many_params_is_an_error() -> None:
    async with link_pool() as open_:
        _, gcs = await start(open_, lambda v, msg: None)
        with pytest.raises(ValueError, match="at most 7"):
            await send_command(gcs, target_system=1, target_component=1, command=ARM, params=(0.0,) * 8)


def answer_requests(v: FakeVehicle, msg: mavlink.MAVLink_message) -> None:
    assert v.link is not None
    if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        v.link.send(
            mavlink.MAVLink_autopilot_version_message(
                mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2, 1, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0
            )
        )  # the message before its ACK: the wrapper must not miss it
        v.ack(msg, ACCEPTED)
    elif msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        v.ack(msg, ACCEPTED)
    else:
        v.ack(msg, mavlink.MAV_RESULT_DENIED)


async def test_request_message_returns_the_message() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await start(open_, answer_requests)
        version = await request_message(
            gcs,
            target_system=VEHICLE_SYSTEM,
            target_component=VEHICLE_COMPONENT,
            message_id=mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            timeout_s=FAST_S,
        )
        assert version.get_type() == "AUTOPILOT_VERSION"
        assert version.capabilities == mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert vehicle.commands[0].param1 == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION


async def test_request_message_denied_raises_command_failed() -> None:
    async with link_pool() as open_:
        _, gcs = await start(open_, answer_requests)
        with pytest.raises(CommandFailed, match="MAV_RESULT_DENIED") as info:
            await request_message(
                gcs, target_system=VEHICLE_SYSTEM, target_component=VEHICLE_COMPONENT,
                message_id=mavlink.MAVLINK_MSG_ID_HOME_POSITION, timeout_s=FAST_S,
            )  # fmt: skip
        assert info.value.result.result == mavlink.MAV_RESULT_DENIED


async def test_set_message_interval_converts_seconds_to_microseconds() -> None:
    async with link_pool() as open_:
        vehicle, gcs = await start(open_, answer_requests)
        message_id = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED

        async def set_interval(interval_s: float | None) -> CommandResult:
            return await set_message_interval(
                gcs, target_system=VEHICLE_SYSTEM, target_component=VEHICLE_COMPONENT,
                message_id=message_id, interval_s=interval_s, timeout_s=FAST_S,
            )  # fmt: skip

        assert (await set_interval(0.02)).accepted
        await set_interval(None)
        await set_interval(0.0)
        assert [(m.param1, m.param2) for m in vehicle.commands] == [
            (message_id, 20000.0),
            (message_id, -1.0),
            (message_id, 0.0),
        ]
        with pytest.raises(ValueError, match="interval_s"):
            await set_interval(-1.0)


def test_command_names() -> None:
    assert command_name(ARM) == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert command_name(65000) == "MAV_CMD(65000)"
