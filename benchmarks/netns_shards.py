"""A fleet split over two network namespaces, flown by one ground station in a third.

``sudo python -m benchmarks.netns_shards [--count 20] [--duration 20] [--speedup 1]`` (root:
it creates namespaces). What scaling past one machine looks like, on one machine:

    namespace gcs   10.213.0.1/30 ── veth ── 10.213.0.2/30  namespace shard0: sitl-fleet --shard 0/2
                    10.213.0.5/30 ── veth ── 10.213.0.6/30  namespace shard1: sitl-fleet --shard 1/2

Each shard serves its half of the generated grid scenario on its own address, with its own
``--sysid-base`` (system ids stay distinct); ``gcs run`` connects to every vehicle with one
``--connect udpout:ADDRESS:PORT`` per vehicle. The namespaces, their veth pairs and every
process are removed at the end, whatever happens. Exit code 0 when the flight succeeded, 77
when ``ip netns`` is not available (not root, no iproute2).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from benchmarks.common import reap
from gcs.flight.demo import SITL_HEARTBEAT_TIMEOUT_S, SITL_STARTUP_TIMEOUT_S
from gcs.scenarios.grid import grid_scenario_toml
from protocol.defaults import DEFAULT_BASE_PORT

UNAVAILABLE = 77
# Two /30 networks, private and only inside the namespaces: (GCS end, shard end).
LINKS = (("10.213.0.1", "10.213.0.2"), ("10.213.0.5", "10.213.0.6"))


class NetnsUnavailable(RuntimeError):
    """``ip netns`` cannot be used here."""


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


class Namespaces:
    """The three namespaces and two veth pairs; a context manager that always removes them."""

    def __init__(self) -> None:
        tag = f"{os.getpid() % 100000}"
        self.gcs = f"fm{tag}-gcs"
        self.shards = [f"fm{tag}-s{k}" for k in range(len(LINKS))]
        self._veths = [(f"fm{tag}g{k}", f"fm{tag}s{k}") for k in range(len(LINKS))]
        self._made: list[str] = []

    def __enter__(self) -> Namespaces:
        if shutil.which("ip") is None or os.geteuid() != 0:
            raise NetnsUnavailable("needs root and iproute2's ip")
        try:
            for ns in (self.gcs, *self.shards):
                _ip("netns", "add", ns)
                self._made.append(ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            for (gcs_end, shard_end), shard, (gcs_ip, shard_ip) in zip(self._veths, self.shards, LINKS):
                _ip("link", "add", gcs_end, "netns", self.gcs, "type", "veth", "peer", "name", shard_end,
                    "netns", shard)
                _ip("-n", self.gcs, "addr", "add", f"{gcs_ip}/30", "dev", gcs_end)
                _ip("-n", shard, "addr", "add", f"{shard_ip}/30", "dev", shard_end)
                _ip("-n", self.gcs, "link", "set", gcs_end, "up")
                _ip("-n", shard, "link", "set", shard_end, "up")
        except (subprocess.CalledProcessError, OSError) as exc:
            self.__exit__(None, None, None)
            detail = exc.stderr.strip() if isinstance(exc, subprocess.CalledProcessError) else str(exc)
            raise NetnsUnavailable(f"ip netns failed: {detail}") from None
        return self

    def __exit__(self, *exc_info: object) -> None:
        # Deleting a namespace deletes the veth ends inside it, and with them their peers.
        for ns in reversed(self._made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        self._made.clear()

    @staticmethod
    def command(ns: str, *argv: str) -> list[str]:
        return ["ip", "netns", "exec", ns, *argv]


def fly(count: int, duration_s: float, speedup: float, workdir: Path) -> tuple[int, str]:
    """Fly the sharded fleet; the ground station's exit code and the output of every process."""
    scenario = workdir / "grid.toml"
    scenario.write_text(grid_scenario_toml(count=count, duration_s=duration_s), encoding="utf-8")
    sizes = [len(part) for part in np.array_split(np.arange(count), len(LINKS))]
    procs: list[subprocess.Popen] = []
    logs: list[Path] = []
    with Namespaces() as ns:
        try:
            urls = []
            for k, (shard, (_, address)) in enumerate(zip(ns.shards, LINKS)):
                log = workdir / f"shard{k}.log"
                logs.append(log)
                procs.append(subprocess.Popen(ns.command(
                    shard, sys.executable, "-m", "sitl_sim", "--scenario", str(scenario),
                    "--shard", f"{k}/{len(LINKS)}", "--bind", address, "--base-port", str(DEFAULT_BASE_PORT),
                    "--sysid-base", str(1 + sum(sizes[:k])), "--speedup", f"{speedup:g}"),
                    stdout=log.open("w"), stderr=subprocess.STDOUT))
                urls += [f"udpout:{address}:{DEFAULT_BASE_PORT + i}" for i in range(sizes[k])]
            deadline = time.monotonic() + SITL_STARTUP_TIMEOUT_S
            for size, log, proc in zip(sizes, logs, procs):
                while f"sitl-fleet: {size} vehicles" not in log.read_text():
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError(f"a shard did not start: {log.read_text()[-400:]}")
                    time.sleep(0.1)
            log = workdir / "gcs.log"
            logs.append(log)
            gcs = subprocess.Popen(ns.command(ns.gcs, sys.executable, "-m", "gcs", "run", str(scenario), "--connect",
                                              *urls, "--no-dashboard",
                                              "--heartbeat-timeout", f"{SITL_HEARTBEAT_TIMEOUT_S:g}"),
                                   stdout=log.open("w"), stderr=subprocess.STDOUT)
            procs.append(gcs)
            code = gcs.wait(timeout=3 * (duration_s + 200.0) / min(speedup, 1.0))
        finally:
            for proc in procs:
                reap(proc)
    return code, "\n".join(f"--- {log.stem}\n{log.read_text().strip()}" for log in logs)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20, help="vehicles, split over the two shards (default 20)")
    parser.add_argument("--duration", type=float, default=20.0, help="formation time, s (default 20)")
    parser.add_argument("--speedup", type=float, default=1.0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="netns-shards-") as tmp:
        try:
            code, output = fly(args.count, args.duration, args.speedup, Path(tmp))
        except NetnsUnavailable as exc:
            print(f"netns_shards: {exc}", file=sys.stderr)
            return UNAVAILABLE
    # Status lines are many; the vehicles' lines, the summaries and any error are what tell.
    keep = re.compile(r"^(---|vehicle sysid|sitl-fleet|scenario|gcs run|\S+ \(system)|.*│")
    print("\n".join(line for line in output.splitlines() if keep.match(line)))
    print(f"netns_shards: gcs run exited {code}", file=sys.stderr)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
