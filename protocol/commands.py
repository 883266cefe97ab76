"""The GCS side of the MAVLink command protocol: COMMAND_LONG / COMMAND_INT -> COMMAND_ACK.

:func:`send_command` subscribes to the matching COMMAND_ACKs before it sends, resends on
timeout (COMMAND_LONG with ``confirmation`` incremented each time), and after a
MAV_RESULT_IN_PROGRESS ACK stops resending and waits, with the longer
``in_progress_timeout_s`` restarted by each progress ACK, for the final result.

An ACK matches when its ``command`` is the one sent, it comes from the target (unless the
target id is 0, broadcast), and its own target fields, when set (MAVLink 2 extensions, 0 if
absent), name this link's system and component. MAVLink has no request id, so keep at most
one command with a given id in flight per target.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

from protocol.dialect import mavlink
from protocol.link import Link, LinkTimeout, Message, Predicate

DEFAULT_TIMEOUT_S = 1.0
"""How long to wait for the first ACK of each attempt."""
DEFAULT_RETRIES = 3
"""Resends after the first attempt (so 4 attempts in all)."""
DEFAULT_IN_PROGRESS_TIMEOUT_S = 10.0
"""How long to wait for the next ACK after a MAV_RESULT_IN_PROGRESS one."""

_ACK_ID = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def command_name(command: int) -> str:
    """``MAV_CMD_...`` name of a command id, or ``MAV_CMD(<id>)`` if the dialect lacks it."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD({command})"


def result_name(result: int) -> str:
    """``MAV_RESULT_...`` name of a result value, or ``MAV_RESULT(<n>)``."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT({result})"


@dataclass(frozen=True)
class CommandResult:
    """The final COMMAND_ACK of a command: MAV_RESULT value, progress (%), result_param2."""

    command: int
    result: int
    progress: int
    result_param2: int

    @property
    def accepted(self) -> bool:
        return self.result == mavlink.MAV_RESULT_ACCEPTED

    def __str__(self) -> str:
        return f"{command_name(self.command)}: {result_name(self.result)}"


class CommandError(Exception):
    """Base class of the command protocol errors."""


class CommandTimeout(CommandError, TimeoutError):
    """No (final) reply arrived after all attempts."""

    def __init__(self, message: str, *, command: int, target_system: int, target_component: int) -> None:
        super().__init__(message)
        self.command = command
        self.target_system = target_system
        self.target_component = target_component


class CommandFailed(CommandError):
    """The vehicle answered, but not with MAV_RESULT_ACCEPTED (raised by the wrappers)."""

    def __init__(self, result: CommandResult, *, target_system: int, target_component: int) -> None:
        super().__init__(f"{result} (target {target_system}/{target_component})")
        self.result = result


def _ack_predicate(link: Link, target_system: int, target_component: int, command: int) -> Predicate:
    own_system, own_component = link.source_system, link.source_component

    def is_ack(msg: Message) -> bool:
        header = msg.get_header()
        return (
            header.msgId == _ACK_ID
            and msg.command == command
            and (target_system == 0 or header.srcSystem == target_system)
            and (target_component == 0 or header.srcComponent == target_component)
            and msg.target_system in (0, own_system)
            and msg.target_component in (0, own_component)
        )

    return is_ack


def _command_message(
    *,
    target_system: int,
    target_component: int,
    command: int,
    params: Sequence[float],
    confirmation: int,
    use_int: bool,
    frame: int,
) -> Message:
    if use_int:
        x, y = round(params[4]), round(params[5])
        if not (_INT32_MIN <= x <= _INT32_MAX and _INT32_MIN <= y <= _INT32_MAX):
            raise ValueError(f"COMMAND_INT x={x}, y={y} do not fit in int32 (pass scaled integers, e.g. deg * 1e7)")
        return mavlink.MAVLink_command_int_message(
            target_system, target_component, frame, command, 0, 0, *params[:4], x, y, params[6]
        )
    return mavlink.MAVLink_command_long_message(target_system, target_component, command, confirmation, *params)


async def send_command(
    link: Link,
    *,
    target_system: int,
    target_component: int,
    command: int,
    params: Sequence[float] = (),
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    in_progress_timeout_s: float = DEFAULT_IN_PROGRESS_TIMEOUT_S,
    use_int: bool = False,
    frame: int = mavlink.MAV_FRAME_GLOBAL,
) -> CommandResult:
    """Send a command and return its final COMMAND_ACK as a :class:`CommandResult`.

    ``params`` holds param1..param7 (missing ones are 0). With ``use_int`` the command goes
    as COMMAND_INT in ``frame``, and params 5 and 6 must be the scaled integers x and y
    (degrees * 1e7 in global frames, metres * 1e4 in local ones). Sends up to
    ``1 + retries`` times, waiting ``timeout_s`` for each. A rejected command is returned,
    not raised. Raises CommandTimeout when no final ACK arrives.
    """
    if len(params) > 7:
        raise ValueError(f"{command_name(command)}: at most 7 params, got {len(params)}")
    padded = [float(p) for p in params] + [0.0] * (7 - len(params))
    target = f"{target_system}/{target_component}"
    with link.subscribe(_ack_predicate(link, target_system, target_component, command)) as acks:
        for attempt in range(retries + 1):
            link.send(
                _command_message(
                    target_system=target_system,
                    target_component=target_component,
                    command=command,
                    params=padded,
                    confirmation=min(attempt, 255),
                    use_int=use_int,
                    frame=frame,
                )
            )
            try:
                ack = cast(mavlink.MAVLink_command_ack_message, await acks.get(timeout_s))
            except LinkTimeout:
                continue
            while ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                try:
                    ack = cast(mavlink.MAVLink_command_ack_message, await acks.get(in_progress_timeout_s))
                except LinkTimeout:
                    raise CommandTimeout(
                        f"{command_name(command)} to {target}: in progress ({ack.progress}%), "
                        f"then no ACK for {in_progress_timeout_s:g} s",
                        command=command,
                        target_system=target_system,
                        target_component=target_component,
                    ) from None
            return CommandResult(
                command=command, result=ack.result, progress=ack.progress, result_param2=ack.result_param2
            )
    raise CommandTimeout(
        f"{command_name(command)} to {target}: no COMMAND_ACK after {retries + 1} attempts of {timeout_s:g} s",
        command=command,
        target_system=target_system,
        target_component=target_component,
    )


async def request_message(
    link: Link,
    *,
    target_system: int,
    target_component: int,
    message_id: int,
    params: Sequence[float] = (),
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
) -> Message:
    """Ask for one message with MAV_CMD_REQUEST_MESSAGE and return it.

    ``params`` are the command's param2..param7 (message-specific). Raises CommandFailed
    if the request is not accepted and CommandTimeout if no ACK, or no message within
    ``timeout_s`` after the ACK, arrives.
    """
    def is_reply(msg: Message) -> bool:
        header = msg.get_header()
        return (
            header.msgId == message_id
            and (target_system == 0 or header.srcSystem == target_system)
            and (target_component == 0 or header.srcComponent == target_component)
        )

    command = mavlink.MAV_CMD_REQUEST_MESSAGE
    with link.subscribe(is_reply) as replies:  # the message may come before the ACK
        result = await send_command(
            link,
            target_system=target_system,
            target_component=target_component,
            command=command,
            params=(float(message_id), *params),
            timeout_s=timeout_s,
            retries=retries,
        )
        if not result.accepted:
            raise CommandFailed(result, target_system=target_system, target_component=target_component)
        try:
            return await replies.get(timeout_s)
        except LinkTimeout:
            raise CommandTimeout(
                f"{command_name(command)} to {target_system}/{target_component}: accepted, "
                f"but message {message_id} did not arrive within {timeout_s:g} s",
                command=command,
                target_system=target_system,
                target_component=target_component,
            ) from None


async def set_message_interval(
    link: Link,
    *,
    target_system: int,
    target_component: int,
    message_id: int,
    interval_s: float | None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
) -> CommandResult:
    """Set a stream's interval with MAV_CMD_SET_MESSAGE_INTERVAL.

    ``interval_s`` > 0 sets the interval, 0 restores the autopilot's default rate, None
    stops the stream. Raises CommandFailed if not accepted, CommandTimeout without an ACK.
    """
    if interval_s is None:
        interval_us = -1.0
    elif interval_s >= 0.0:
        interval_us = float(round(interval_s * 1e6))
    else:
        raise ValueError(f"interval_s must be >= 0 or None (stop), got {interval_s}")
    result = await send_command(
        link,
        target_system=target_system,
        target_component=target_component,
        command=mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        params=(float(message_id), interval_us),
        timeout_s=timeout_s,
        retries=retries,
    )
    if not result.accepted:
        raise CommandFailed(result, target_system=target_system, target_component=target_component)
    return result
