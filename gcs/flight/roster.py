"""Which autopilot flies as which vehicle: the autopilots heard on every link, by (network, system id). No I/O.

A link may carry one autopilot or a whole fleet (a router, a telemetry radio, PX4's
multi-vehicle GCS port). The ground station hears every autopilot on every link
(:class:`HeardAutopilot`) and assigns them to the scenario's vehicles:

- **one link per vehicle** (as many distinct connection strings as vehicles, no
  ``--vehicles``): vehicle i is the first autopilot heard on link i (with its expected system
  id, if given), as before there were shared links;
- **otherwise**, once the scenario's number of autopilots is heard across all links: in
  ascending (network, system id), networks in the order given; or exactly those of
  ``--vehicles``, in its order.

A network is a group of links with system ids of its own (a fleet past 254 vehicles is
several), so a vehicle is known by (network, system id); one network has the name ``""``.
Two autopilots with the same (network, system id), on two links, with two component ids,
or from two addresses of one link, stop the start (:class:`DuplicateSystemId`, naming
both); so does an autopilot using the ground station's own id. Autopilots heard but not
assigned are the fleet's *other systems*, left alone.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from gcs.flight.vehicle import DuplicateSystemId
from protocol.dialect import mavlink
from protocol.link import Message

VehicleId = tuple[str, int]
"""(network name, system id); the network of a single-network ground station is ``""``."""


@dataclass(frozen=True, kw_only=True)
class HeardAutopilot:
    """One autopilot heard: where (network, link, the address it sends from) and its first HEARTBEAT."""

    network: str
    link_index: int
    url: str
    origin: str  # the address (UDP) or connection (TCP) it sends from, printable
    heartbeat: Message

    @property
    def system_id(self) -> int:
        return self.heartbeat.get_srcSystem()

    @property
    def component_id(self) -> int:
        return self.heartbeat.get_srcComponent()

    @property
    def key(self) -> VehicleId:
        return (self.network, self.system_id)

    def describe(self) -> str:
        """``system 3 (PX4 quadrotor, component 1, from 127.0.0.1:14541) on udpin:0.0.0.0:14550``."""
        network = f"network {self.network} " if self.network else ""
        return (f"{network}system {self.system_id} ({_autopilot_name(self.heartbeat.autopilot)} "
                f"{_type_name(self.heartbeat.type)}, component {self.component_id}, from {self.origin}) on {self.url}")


def format_vehicle_id(vehicle_id: VehicleId) -> str:
    """``7`` or ``north:7``, as ``--vehicles`` takes it."""
    network, sysid = vehicle_id
    return f"{network}:{sysid}" if network else str(sysid)


def parse_vehicle_ids(text: str) -> tuple[VehicleId, ...]:
    """``--vehicles 3,1,2`` or ``north:1,south:1``: vehicle ids in scenario order; ValueError, one line."""
    ids: list[VehicleId] = []
    for item in text.split(","):
        network, _, sysid = item.strip().rpartition(":")
        if not sysid.isdigit() or not 1 <= int(sysid) <= 254:
            raise ValueError(f"--vehicles: {item.strip()!r} is not a system id 1..254 (or NETWORK:SYSID)")
        ids.append((network, int(sysid)))
    if len(set(ids)) != len(ids):
        raise ValueError(f"--vehicles {text}: a vehicle is named twice")
    return tuple(ids)


class Roster:
    """The autopilots heard so far, at most one per (network, system id), in the order heard.

    Args:
        gcs_system_id: the ground station's own id, which no autopilot may use.
    """

    def __init__(self, *, gcs_system_id: int) -> None:
        self.gcs_system_id = gcs_system_id
        self.heard: dict[VehicleId, HeardAutopilot] = {}

    def hear(self, autopilot: HeardAutopilot) -> bool:
        """Note ``autopilot``; False if it was heard before. DuplicateSystemId if another one has its id."""
        if autopilot.system_id == self.gcs_system_id:
            raise DuplicateSystemId(f"the autopilot on {autopilot.url} has system id {autopilot.system_id}, the "
                                    f"ground station's own; give the GCS another one (--gcs-sysid)")
        known = self.heard.get(autopilot.key)
        if known is None:
            self.heard[autopilot.key] = autopilot
            return True
        if (known.link_index, known.component_id, known.origin) != (
                autopilot.link_index, autopilot.component_id, autopilot.origin):
            raise duplicate(known, autopilot)
        return False

    def per_link(self, expected: Sequence[int | None]) -> list[HeardAutopilot] | None:
        """One link per vehicle: vehicle i the first autopilot heard on link i (with system id
        ``expected[i]`` unless None); None while a link has none."""
        chosen = []
        for i, sysid in enumerate(expected):
            match = next((a for a in self.heard.values()
                          if a.link_index == i and (sysid is None or a.system_id == sysid)), None)
            if match is None:
                return None
            chosen.append(match)
        return chosen

    def pooled(self, count: int, *, networks: Sequence[str],
               wanted: Sequence[VehicleId | None] | None = None) -> list[HeardAutopilot] | None:
        """``count`` distinct autopilots: vehicle i the one named ``wanted[i]``, the vehicles with no
        name (None, or no ``wanted``) the others in ascending (network as ordered in ``networks``,
        system id); None while too few are heard."""
        slots = list(wanted) if wanted is not None else [None] * count
        named = {key for key in slots if key is not None}
        if not named <= self.heard.keys():
            return None
        order = {name: i for i, name in enumerate(networks)}
        free = iter(sorted(self.heard.keys() - named, key=lambda key: (order.get(key[0], len(order)), key[1])))
        chosen = []
        for key in slots:
            key = key if key is not None else next(free, None)
            if key is None:
                return None
            chosen.append(self.heard[key])
        return chosen


def duplicate(first: HeardAutopilot, second: HeardAutopilot) -> DuplicateSystemId:
    """The error for two autopilots answering with one (network, system id), naming both."""
    network = f"network {first.network}: " if first.network else ""
    if first.url != second.url:
        return DuplicateSystemId(f"{network}system id {first.system_id} answers on both {first.url} and "
                                 f"{second.url} (component {first.component_id} from {first.origin}, component "
                                 f"{second.component_id} from {second.origin}); give every vehicle its own system id")
    return DuplicateSystemId(f"{network}system id {first.system_id} answers twice on {first.url}: component "
                             f"{first.component_id} from {first.origin} and component {second.component_id} from "
                             f"{second.origin}; give every vehicle its own system id")


def _type_name(mav_type: int) -> str:
    entry = mavlink.enums["MAV_TYPE"].get(mav_type)
    return entry.name.removeprefix("MAV_TYPE_").lower() if entry is not None else f"MAV_TYPE({mav_type})"


def _autopilot_name(autopilot: int) -> str:
    entry = mavlink.enums["MAV_AUTOPILOT"].get(autopilot)
    return entry.name.removeprefix("MAV_AUTOPILOT_") if entry is not None else f"MAV_AUTOPILOT({autopilot})"
