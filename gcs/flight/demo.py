"""Fly a scenario against a simulated fleet in about a minute (``gcs demo``).

Starts ``sitl-fleet`` for the scenario as a subprocess (``python -m sitl_sim``) on free
loopback ports, sped up so that the whole formation takes about ``DEMO_WALL_TIME_S`` of wall
time, flies it with ``gcs run``'s flight in this process, and stops the subprocess on the way
out, whatever happens (SIGTERM, then SIGKILL if it does not exit). The subprocess gets its
own session, so a Ctrl-C in the terminal reaches only the ground station, which lands the
vehicles before the simulator is stopped; a closed terminal (SIGHUP) and SIGTERM do the same.
A ground station killed outright cannot stop anything: the subprocess is started with
``--parent-pid`` of this process and stops by itself when this process exits
(:mod:`sitl_sim.parent_watch`), so no path leaves a fleet running.

With a signing key both sides sign: the subprocess gets the key in a temporary file
readable only by us (not on its command line, where any user could read it), deleted as
soon as the fleet is up.
"""
from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import sys
import tempfile
from collections.abc import Sequence
from typing import IO

from gcs.defaults import DEFAULT_SETPOINT_FORM, DEMO_WALL_TIME_S, SetpointForm
from gcs.flight.fleet_view import FlightStatus
from gcs.flight.flight_log import FlightLog
from gcs.flight.run import (STOP_SIGNALS, Display, FlightFailed, FormationFlight, RunConfig, RunResult, default_urls,
                            watched)
from gcs.scenarios.scenario import Scenario
from protocol.defaults import DEFAULT_HOST, DEFAULT_SYSID_BASE

# The first start compiles the physics kernels (numba caches them afterwards).
SITL_STARTUP_TIMEOUT_S = 120.0
SITL_STOP_TIMEOUT_S = 5.0
SITL_HEARTBEAT_TIMEOUT_S = 30.0
PORT_ATTEMPTS = 20
STDERR_TAIL_LINES = 5


class SitlFailed(RuntimeError):
    """``sitl-fleet`` did not start or died; the message says why."""


def demo_speedup(scenario: Scenario, duration_s: float | None = None) -> float:
    """The speed-up that flies ``duration_s`` (default: the scenario's) in about a minute, at least 1."""
    duration = scenario.duration_s if duration_s is None else duration_s
    return max(1.0, duration / DEMO_WALL_TIME_S)


def free_udp_base(count: int, *, host: str = DEFAULT_HOST) -> int:
    """A port P such that P..P+count-1 are free UDP ports on ``host`` (probed by binding)."""
    for _ in range(PORT_ATTEMPTS):
        with contextlib.ExitStack() as stack:
            first = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            first.bind((host, 0))
            base = first.getsockname()[1]
            if base + count - 1 > 65535:
                continue
            try:
                for port in range(base + 1, base + count):
                    stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM)).bind((host, port))
            except OSError:
                continue
            return base
    raise SitlFailed(f"no {count} consecutive free UDP ports on {host} after {PORT_ATTEMPTS} tries")


class SitlFleetProcess:
    """A running ``sitl-fleet`` subprocess; use :meth:`start` and always :meth:`stop`."""

    def __init__(self, process: asyncio.subprocess.Process, stderr: IO[bytes], base_port: int,
                 key_file: IO[bytes] | None = None) -> None:
        self.process = process
        self.base_port = base_port
        self._stderr = stderr
        self._key_file = key_file
        self._drain: asyncio.Task[None] | None = None

    @classmethod
    async def start(cls, scenario: str, *, speedup: float, autopilot: str, count: int,
                    sysid_base: int = DEFAULT_SYSID_BASE, signing_key: bytes | None = None,
                    extra_args: Sequence[str] = ()) -> SitlFleetProcess:
        """Start the fleet for ``scenario`` (name or path) and wait until it serves every vehicle;
        with ``signing_key`` (32 bytes) its vehicles sign (``sitl-fleet --signing-key``);
        ``extra_args`` go to ``sitl-fleet`` as they are (``--loss 20%``, ``--kill 1@+60``).

        Raises:
            SitlFailed: it exited or stayed silent for ``SITL_STARTUP_TIMEOUT_S``.
        """
        base = free_udp_base(count)
        stderr = tempfile.TemporaryFile()
        signing: list[str] = []
        key_file = None
        if signing_key is not None:
            key_file = tempfile.NamedTemporaryFile(prefix="sitl-key-", suffix=".hex")  # mode 0600
            key_file.write(signing_key.hex().encode())
            key_file.flush()
            signing = ["--signing-key", key_file.name]
        try:
            process = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "sitl_sim", "--scenario", scenario, "--speedup", f"{speedup:g}",
                "--autopilot", autopilot, "--base-port", str(base), "--sysid-base", str(sysid_base),
                "--parent-pid", str(os.getpid()), *signing, *extra_args,
                stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.PIPE, stderr=stderr,
                start_new_session=True)
        except OSError as exc:
            stderr.close()
            if key_file is not None:
                key_file.close()
            raise SitlFailed(f"cannot start {sys.executable} -m sitl_sim: {exc.strerror or exc}") from None
        fleet = cls(process, stderr, base, key_file)
        try:
            async with asyncio.timeout(SITL_STARTUP_TIMEOUT_S):  # not wait_for: it can drop a cancellation in 3.11
                await fleet._wait_ready()
        except TimeoutError:
            await fleet.stop()
            raise SitlFailed(f"sitl-fleet did not report ready within {SITL_STARTUP_TIMEOUT_S:g} s") from None
        except BaseException:
            await fleet.stop()
            raise
        return fleet

    async def _wait_ready(self) -> None:
        """Read stdout up to the line announcing the fleet, then keep draining it in the background."""
        assert self.process.stdout is not None
        while True:
            line = await self.process.stdout.readline()
            if not line:
                code = await self.process.wait()
                raise SitlFailed(f"sitl-fleet exited with code {code} while starting{self.stderr_tail()}")
            if line.startswith(b"sitl-fleet:"):
                break
        self._forget_key()  # read at start-up: the fleet is serving
        self._drain = asyncio.get_running_loop().create_task(self._drain_stdout())

    async def _drain_stdout(self) -> None:
        assert self.process.stdout is not None
        while await self.process.stdout.read(65536):
            pass

    def _forget_key(self) -> None:
        if self._key_file is not None:
            self._key_file.close()  # deletes it
            self._key_file = None

    def stderr_tail(self) -> str:
        """``: <last lines of its stderr>``, or nothing."""
        self._stderr.seek(0)
        lines = self._stderr.read().decode(errors="replace").strip().splitlines()[-STDERR_TAIL_LINES:]
        return f": {' | '.join(lines)}" if lines else ""

    @property
    def exited(self) -> bool:
        return self.process.returncode is not None

    async def stop(self) -> None:
        """Terminate, wait up to ``SITL_STOP_TIMEOUT_S``, then kill; idempotent."""
        process = self.process
        if process.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                process.terminate()
            try:
                async with asyncio.timeout(SITL_STOP_TIMEOUT_S):
                    await asyncio.shield(process.wait())
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    process.kill()
                await process.wait()
        if self._drain is not None:
            self._drain.cancel()
        self._forget_key()
        self._stderr.close()


async def fly_demo(scenario: Scenario, scenario_arg: str, *, speedup: float, autopilot: str,
                   duration_s: float | None, rate_hz: float, display: Display | None = None,
                   log: FlightLog | None = None, signing_key: bytes | None = None,
                   sitl_args: Sequence[str] = (), setpoints: SetpointForm = DEFAULT_SETPOINT_FORM) -> RunResult:
    """Start the fleet, fly the scenario against it (``display`` showing it, ``log`` recording
    it), stop the fleet. ``signing_key``: both sides sign with it; ``sitl_args``: more
    ``sitl-fleet`` options (impairment, faults); ``setpoints``: the form, see :class:`RunConfig`.

    SIGINT/SIGTERM/SIGHUP: before the flight they stop the start-up; during it the vehicles land.

    Raises:
        FlightFailed: the flight failed, or ``sitl-fleet`` did.
    """
    loop = asyncio.get_running_loop()
    main = asyncio.current_task()
    assert main is not None
    flight: FormationFlight | None = None
    stopping = False

    def on_signal() -> None:
        if flight is not None:
            flight.interrupt()
        elif not stopping:  # stopping the subprocess is bounded; let it finish
            main.cancel()

    for sig in STOP_SIGNALS:
        loop.add_signal_handler(sig, on_signal)
    status = FlightStatus(scenario, phase=f"starting sitl-fleet: {scenario.vehicle_count} {autopilot} "
                                          f"vehicle(s) at {speedup:.1f}x")

    async def start_and_fly() -> RunResult:
        nonlocal flight, stopping
        try:
            sitl = await SitlFleetProcess.start(scenario_arg, speedup=speedup, autopilot=autopilot,
                                                count=scenario.vehicle_count, signing_key=signing_key,
                                                extra_args=sitl_args)
        except SitlFailed as exc:
            raise FlightFailed(str(exc), metrics=None) from None
        try:
            config = RunConfig(urls=default_urls(scenario.vehicle_count, base_port=sitl.base_port),
                               expected_system_ids=tuple(DEFAULT_SYSID_BASE + i for i in range(scenario.vehicle_count)),
                               duration_s=duration_s, rate_hz=rate_hz, heartbeat_timeout_s=SITL_HEARTBEAT_TIMEOUT_S,
                               signing_key=signing_key, setpoints=setpoints)
            flight = FormationFlight(scenario, config, status=status, log=log)
            try:
                return await flight.fly()
            except FlightFailed as exc:
                if sitl.exited:
                    raise FlightFailed(f"sitl-fleet exited with code {sitl.process.returncode}"
                                       f"{sitl.stderr_tail()}; {exc}", metrics=exc.metrics,
                                       setpoint_gap_warnings=exc.setpoint_gap_warnings) from None
                raise
        finally:
            flight, stopping = None, True
            await sitl.stop()

    try:
        return await watched(start_and_fly(), status, display)
    finally:
        for sig in STOP_SIGNALS:
            loop.remove_signal_handler(sig)
