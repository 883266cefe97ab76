"""Real ArduCopter and PX4 SITL instances on free ports and instance numbers, always stopped.

The firmware is a tool beside the project (``../shared/peers/README.md``): it is found through
``FORMATION_ARDUCOPTER`` / ``FORMATION_PX4`` (the path of a launcher script, or of the folder
holding it) or in ``../shared/peers`` beside the project root. :class:`PeerSet` starts instances
and stops every one of them when it closes (SIGTERM to the process group, SIGKILL after
:data:`STOP_TIMEOUT_S`), also on an exception, on interpreter exit, and (through the kernel's
parent-death signal) when the process that started them is killed.

Ports, per instance ``I`` (README; all probed by binding before an instance is used):

- ArduCopter: MAVLink on TCP 5760+10·I (SERIAL0, the one a ground station uses), spares on TCP
  5762+10·I and 5763+10·I, RC input on UDP 5501+10·I.
- PX4: offboard/API link listens on UDP 14580+I and sends to 14540+I (a ground station binds
  that one); GCS link 18570+I → 14550, payload 14280+I → 14030+I, gimbal 13030+I → 13280+I,
  SIH display 19450+I → 19410+I, and the lock file ``/tmp/px4_lock-I``. Only I in 0-9: from 10
  on, PX4's startup script sends every offboard link to 14549. UDP 14550 is not checked: every
  PX4 instance sends its GCS link there by design, whoever listens.

Linux only, as the binaries are.
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
import errno
import fcntl
import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

Family = Literal["arducopter", "px4"]

ROOT = Path(__file__).resolve().parents[1]
SHARED_PEERS = ROOT.parent / "shared" / "peers"
ENVIRONMENT_VARIABLES: dict[Family, str] = {"arducopter": "FORMATION_ARDUCOPTER", "px4": "FORMATION_PX4"}
LAUNCHERS: dict[Family, str] = {"arducopter": "run-arducopter", "px4": "run-px4"}

DEFAULT_HOME_DEG_M = (53.567, 10.106, 10.0)  # lat, lon (deg), altitude (m AMSL); the README's
STOP_TIMEOUT_S = 10.0  # SIGTERM, then this long for the group to exit, then SIGKILL
READY_TIMEOUT_S = 30.0  # wall time for an instance to bind its MAVLink port
START_ATTEMPTS = 3  # instances tried when one exits before it is ready (a port taken meanwhile)
ARDUCOPTER_INSTANCES = range(0, 50)
PX4_INSTANCES = range(0, 10)
PX4_LOCK_FILE = "/tmp/px4_lock-{instance}"
_PR_SET_PDEATHSIG = 1


class PeerNotFound(LookupError):
    """No launcher of that family: the message says where it was looked for."""


class PeerStartError(RuntimeError):
    """An instance exited or stayed silent while starting; the message ends with its log."""


@dataclass(frozen=True, kw_only=True)
class Home:
    """Where an instance boots: WGS-84 latitude and longitude (deg), altitude (m AMSL), heading (deg)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_deg: float = 0.0

    def arducopter_arg(self) -> str:
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:g},{self.heading_deg:g}"

    def px4_arg(self) -> str:
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:g}"


DEFAULT_HOME = Home(lat_deg=DEFAULT_HOME_DEG_M[0], lon_deg=DEFAULT_HOME_DEG_M[1], alt_m=DEFAULT_HOME_DEG_M[2])


def find_launcher(family: Family) -> Path:
    """The launcher script of ``family``: from its environment variable, else ``../shared/peers``.

    Raises :class:`PeerNotFound` saying where it looked.
    """
    variable = ENVIRONMENT_VARIABLES[family]
    name = LAUNCHERS[family]
    given = os.environ.get(variable)
    candidates = [Path(given)] if given else [SHARED_PEERS / family]
    for candidate in candidates:
        script = candidate / name if candidate.is_dir() else candidate
        if script.is_file() and os.access(script, os.X_OK):
            return script
    where = f"{variable}={given}" if given else f"{variable} unset and {SHARED_PEERS / family / name}"
    raise PeerNotFound(f"{family} SITL not found: {where} is not an executable {name}")


def arducopter_ports(instance: int) -> tuple[tuple[str, int], ...]:
    """(protocol, port) of everything an ArduCopter instance binds."""
    base = 10 * instance
    return (("tcp", 5760 + base), ("tcp", 5762 + base), ("tcp", 5763 + base), ("udp", 5501 + base))


def px4_ports(instance: int) -> tuple[tuple[str, int], ...]:
    """(protocol, port) of everything a PX4 instance binds or sends to for itself alone."""
    return tuple(("udp", base + instance)
                 for base in (14540, 14580, 18570, 14280, 14030, 13030, 13280, 19450, 19410))


def port_free(kind: str, port: int) -> bool:
    """Whether ``port`` can be bound on every address (so on 127.0.0.1 too) right now."""
    sock_type = socket.SOCK_STREAM if kind == "tcp" else socket.SOCK_DGRAM
    with socket.socket(socket.AF_INET, sock_type) as sock:
        if kind == "tcp":
            # A listener binds with SO_REUSEADDR too; without it a TIME_WAIT leftover would count.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def px4_lock_held(instance: int) -> bool:
    """Whether a running PX4 holds ``/tmp/px4_lock-I`` (a POSIX lock it takes at start)."""
    try:
        with open(PX4_LOCK_FILE.format(instance=instance), "rb+") as f:
            try:
                fcntl.lockf(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                return exc.errno in (errno.EACCES, errno.EAGAIN)
            fcntl.lockf(f, fcntl.LOCK_UN)
    except FileNotFoundError:
        return False
    except PermissionError:
        return True
    return False


def instance_free(family: Family, instance: int) -> bool:
    """Whether every port of ``instance`` (and, for PX4, its lock) is free now."""
    if family == "px4":
        return not px4_lock_held(instance) and all(port_free(*p) for p in px4_ports(instance))
    return all(port_free(*p) for p in arducopter_ports(instance))


def bound_ports(pid: int) -> set[tuple[str, int]]:
    """(protocol, local port) of the sockets process ``pid`` holds (TCP: listening ones only)."""
    inodes = set()
    with contextlib.suppress(OSError):
        for fd in os.listdir(f"/proc/{pid}/fd"):
            with contextlib.suppress(OSError):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
    found = set()
    for kind in ("tcp", "udp"):
        with contextlib.suppress(OSError), open(f"/proc/{pid}/net/{kind}", encoding="ascii") as table:
            next(table)
            for row in table:
                fields = row.split()
                listening = kind == "udp" or fields[3] == "0A"
                if fields[9] in inodes and listening:
                    found.add((kind, int(fields[1].rsplit(":", 1)[1], 16)))
    return found


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the process that started it dies (Linux prctl)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass(kw_only=True)
class Peer:
    """One running instance: its family, instance number, system id, home, process and files."""

    family: Family
    instance: int
    sysid: int
    home: Home
    process: subprocess.Popen[bytes]
    workdir: Path
    log_path: Path

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def url(self) -> str:
        """The connection string a ground station opens to this instance."""
        if self.family == "arducopter":
            return f"tcp:127.0.0.1:{5760 + 10 * self.instance}"
        return f"udpin:127.0.0.1:{14540 + self.instance}"

    @property
    def ports(self) -> tuple[tuple[str, int], ...]:
        return arducopter_ports(self.instance) if self.family == "arducopter" else px4_ports(self.instance)

    def log_tail(self, lines: int = 30) -> str:
        """The last lines the instance printed (stdout and stderr)."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])


_RESERVED: set[tuple[Family, int]] = set()  # instances some PeerSet of this process is starting or running
_OPEN_SETS: list[PeerSet] = []


@atexit.register
def _stop_all_at_exit() -> None:
    for peer_set in list(_OPEN_SETS):
        peer_set.close()


@dataclass
class PeerSet:
    """The instances one test (or one probe) runs; :meth:`close` stops them all, whatever happened.

    Use as a context manager. Each instance gets its own working directory under one temporary
    folder, removed on close.
    """

    stop_timeout_s: float = STOP_TIMEOUT_S
    ready_timeout_s: float = READY_TIMEOUT_S
    peers: list[Peer] = field(default_factory=list)
    _root: Path | None = None
    _px4_bin: Path | None = None

    def __enter__(self) -> PeerSet:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _folder(self) -> Path:
        if self._root is None:
            self._root = Path(tempfile.mkdtemp(prefix="formation-peers-"))
            _OPEN_SETS.append(self)
        return self._root

    def arducopter(self, count: int = 1, *, homes: Sequence[Home] | None = None,
                   sysids: Sequence[int] | None = None, speedup: float = 1.0,
                   defaults: Sequence[Path] = ()) -> list[Peer]:
        """Start ``count`` ArduCopter SITL instances, each at ``homes[k]`` with ``sysids[k]``.

        Defaults: every one at :data:`DEFAULT_HOME`, system ids 1..count. ``defaults`` are
        extra ``.parm`` files applied after ArduPilot's SITL defaults. Returns once each listens
        on its MAVLink TCP port (its HEARTBEAT follows within about a second).
        """
        launcher = find_launcher("arducopter")
        homes = list(homes) if homes is not None else [DEFAULT_HOME] * count
        sysids = list(sysids) if sysids is not None else list(range(1, count + 1))
        if len(homes) != count or len(sysids) != count:
            raise ValueError(f"{count} instances need {count} homes and system ids, got {len(homes)} and {len(sysids)}")
        started = []
        for home, sysid in zip(homes, sysids):
            def argv(instance: int, workdir: Path, home: Home = home, sysid: int = sysid) -> list[str]:
                args = [str(launcher), "--instance", str(instance), "--sysid", str(sysid),
                        "--home", home.arducopter_arg(), "--speedup", f"{speedup:g}", "--dir", str(workdir)]
                if defaults:
                    args += ["--defaults", ",".join(str(Path(p).resolve()) for p in defaults)]
                return args
            started.append(self._start("arducopter", argv, home=home, sysid_of=lambda _i, s=sysid: s))
        return started

    def px4(self, count: int = 1, *, homes: Sequence[Home] | None = None, speed: float = 1.0,
            params: dict[str, float | int] | None = None) -> list[Peer]:
        """Start ``count`` PX4 SITL (SIH) instances at ``homes`` (default :data:`DEFAULT_HOME`).

        Their system ids are instance + 1 (PX4's startup script), read from :attr:`Peer.sysid`.
        ``params`` are set at boot. Returns once each has bound its offboard port (UDP 14580+I);
        its first HEARTBEAT to 14540+I follows within a second or so.
        """
        launcher = self._px4_launcher(find_launcher("px4"))
        homes = list(homes) if homes is not None else [DEFAULT_HOME] * count
        if len(homes) != count:
            raise ValueError(f"{count} instances need {count} homes, got {len(homes)}")
        started = []
        for home in homes:
            def argv(instance: int, workdir: Path, home: Home = home) -> list[str]:
                args = [str(launcher), "--instance", str(instance), "--home", home.px4_arg(),
                        "--speed", f"{speed:g}", "--dir", str(workdir)]
                for name, value in (params or {}).items():
                    args += ["--param", f"{name}={value}"]
                return args
            started.append(self._start("px4", argv, home=home, sysid_of=lambda i: i + 1))
        return started

    def _px4_launcher(self, launcher: Path) -> Path:
        """``launcher``, or a copy of its folder's layout whose ``bin/px4-*`` are links to ``px4``.

        ``run-px4`` uses ``bin/px4-<module>`` when they exist, and makes links itself only when
        they are missing. Copied without links (git, some archives), they arrive as small files
        holding the word ``px4``, not executable, and every module call of the startup script
        fails ("px4-param: Permission denied"). The layout made here is what the links would be.
        """
        folder = launcher.parent
        probe = folder / "bin" / "px4-param"
        if not probe.exists() or os.access(probe, os.X_OK) or not (folder / "aliases.txt").is_file():
            return launcher
        if self._px4_bin is None:
            shadow = self._folder() / "px4-launcher"
            (shadow / "bin").mkdir(parents=True)
            for name in (launcher.name, "etc", "aliases.txt"):
                (shadow / name).symlink_to(folder / name)
            for name in ("px4", "px4-alias.sh"):
                (shadow / "bin" / name).symlink_to(folder / "bin" / name)
            for alias in (folder / "aliases.txt").read_text().split():
                (shadow / "bin" / alias).symlink_to("px4")
            self._px4_bin = shadow
        return self._px4_bin / launcher.name

    def _free_instances(self, family: Family) -> Iterator[int]:
        candidates = list(PX4_INSTANCES if family == "px4" else ARDUCOPTER_INSTANCES)
        # Start at a random place: other processes on the machine pick instances the same way.
        shift = random.randrange(len(candidates))
        for instance in candidates[shift:] + candidates[:shift]:
            if (family, instance) not in _RESERVED and instance_free(family, instance):
                yield instance

    def _start(self, family: Family, argv, *, home: Home, sysid_of) -> Peer:
        failures = []
        for instance in self._free_instances(family):
            if len(failures) >= START_ATTEMPTS:
                break
            _RESERVED.add((family, instance))
            workdir = self._folder() / f"{family}-{instance}"
            workdir.mkdir()
            log_path = workdir.with_suffix(".log")
            with open(log_path, "wb") as log:
                process = subprocess.Popen(argv(instance, workdir), stdin=subprocess.DEVNULL, stdout=log,
                                           stderr=subprocess.STDOUT, cwd=workdir, start_new_session=True,
                                           preexec_fn=_die_with_parent)
            peer = Peer(family=family, instance=instance, sysid=sysid_of(instance), home=home,
                        process=process, workdir=workdir, log_path=log_path)
            self.peers.append(peer)
            main_port = ("tcp", 5760 + 10 * instance) if family == "arducopter" else ("udp", 14580 + instance)
            deadline = time.monotonic() + self.ready_timeout_s
            while process.poll() is None and time.monotonic() < deadline:
                if main_port in bound_ports(process.pid):
                    return peer
                time.sleep(0.05)
            alive = process.poll() is None
            self._stop(peer)
            failures.append(f"instance {instance}: {'silent' if alive else f'exited with {process.returncode}'}"
                            f"\n{peer.log_tail()}")
            if alive:
                break
        if not failures:
            raise PeerStartError(f"{family}: no free instance (every port set of "
                                 f"{'0-9' if family == 'px4' else '0-49'} is taken)")
        raise PeerStartError(f"{family} did not start:\n" + "\n".join(failures))

    def _stop(self, peer: Peer) -> None:
        """SIGTERM to the instance's process group, SIGKILL after the timeout; reaped either way."""
        pgid = peer.process.pid  # start_new_session: the leader's pid is the group's id
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pgid, signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout_s
        while time.monotonic() < deadline:
            peer.process.poll()
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pgid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            peer.process.wait(self.stop_timeout_s)
        _RESERVED.discard((peer.family, peer.instance))

    def close(self) -> None:
        """Stop every instance (newest first) and remove the working directories."""
        while self.peers:
            self._stop(self.peers.pop())
        if self._root is not None:
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None
        if self in _OPEN_SETS:
            _OPEN_SETS.remove(self)
