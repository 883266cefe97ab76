"""The ground station's ``.tlog`` of a flight: every packet of every link, and its notes.

Besides the packets, the log holds notes that ``gcs replay`` uses to find the formation in
the packet stream. They are frames from the ground station's own ids (its system id,
MAV_COMP_ID_MISSIONPLANNER), written to the log only, never sent; any tlog reader shows them:

- STATUSTEXT ``formation: scenario NAME``: the first record, before any link is open;
- STATUSTEXT ``formation: order S0 S1 ...`` (as many as needed): the vehicles' system ids in
  scenario order;
- STATUSTEXT ``formation: start R Hz leader S``: the formation starts, ticking at R Hz of
  vehicle time, led by system S;
- NAMED_VALUE_INT ``fm_tick`` = k, ``time_boot_ms`` the leader's vehicle time: tick k was
  sampled here, from the state every packet before it had given (MAVExplorer can graph it);
- STATUSTEXT ``formation: done`` (after the last tick) or ``formation: stopped`` (cut short).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from gcs.flight.ground_station import GCS_COMPONENT_ID
from protocol.defaults import GCS_SYSTEM_ID
from protocol.dialect import mavlink
from protocol.link import Direction, Message
from protocol.tlog import TlogWriter

NOTE_PREFIX = "formation: "
TICK_NAME = "fm_tick"
STATUSTEXT_MAX_CHARS = 50

NoteKind = Literal["scenario", "order", "start", "tick", "done", "stopped"]


@dataclass(frozen=True)
class Note:
    """A parsed note. ``scenario``: ``text``; ``order``: ``system_ids``; ``start``: ``rate_hz`` and
    ``system_ids`` = (leader,); ``tick``: ``tick``; ``done`` and ``stopped``: nothing."""

    kind: NoteKind
    text: str = ""
    system_ids: tuple[int, ...] = ()
    rate_hz: float = 0.0
    tick: int = 0


def parse_note(msg: Message) -> Note | None:
    """The note ``msg`` carries, or None if it is not one (any sender: the GCS id is configurable)."""
    kind = msg.get_type()
    if kind == "NAMED_VALUE_INT":
        return Note("tick", tick=msg.value) if msg.name == TICK_NAME else None
    if kind != "STATUSTEXT" or not msg.text.startswith(NOTE_PREFIX):
        return None
    word, _, rest = msg.text.removeprefix(NOTE_PREFIX).partition(" ")
    try:
        if word == "scenario" and rest:
            return Note("scenario", text=rest)
        if word == "order":
            return Note("order", system_ids=tuple(int(s) for s in rest.split()))
        if word == "start":
            rate, hz, leader_word, leader = rest.split()
            if hz == "Hz" and leader_word == "leader":
                return Note("start", rate_hz=float(rate), system_ids=(int(leader),))
        if word in ("done", "stopped") and not rest:
            return Note(word)  # type: ignore[arg-type]
    except ValueError:
        return None
    return None


class FlightLog:
    """A ``.tlog`` being written for ``gcs run``: :attr:`tap` goes on every link.

    Args:
        path: the file (replaced if it exists).
        system_id: the ground station's system id, which the notes are from.

    Raises:
        TlogError: the file cannot be created.
    """

    def __init__(self, path: Path, *, system_id: int = GCS_SYSTEM_ID) -> None:
        self.tlog = TlogWriter(path)
        self.tap: Callable[[Direction, bytes], None] = self.tlog.tap
        """A link's ``packet_tap``."""
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=GCS_COMPONENT_ID)

    @property
    def path(self) -> Path:
        return self.tlog.path

    @property
    def error(self) -> str | None:
        """Why recording stopped early, if it did."""
        return self.tlog.error

    def _write(self, msg: Message) -> None:
        mav = self._mav
        frame = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        self.tlog.write(frame)

    def _note(self, text: str) -> None:
        self._write(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, (NOTE_PREFIX + text).encode()))

    def note_scenario(self, name: str) -> None:
        """Record which scenario is flown (a name longer than a STATUSTEXT holds is cut)."""
        self._note(f"scenario {name}"[: STATUSTEXT_MAX_CHARS - len(NOTE_PREFIX)])

    def note_start(self, *, rate_hz: float, system_ids: Sequence[int], leader_system_id: int) -> None:
        """Record the vehicles' order and that the formation starts now, at ``rate_hz``."""
        room = STATUSTEXT_MAX_CHARS - len(NOTE_PREFIX) - len("order")
        chunk = ""
        for sysid in system_ids:
            if len(chunk) + len(f" {sysid}") > room:
                self._note(f"order{chunk}")
                chunk = ""
            chunk += f" {sysid}"
        self._note(f"order{chunk}")
        self._note(f"start {rate_hz!r} Hz leader {leader_system_id}")

    def note_tick(self, tick: int, *, time_s: float) -> None:
        """Record that tick ``tick`` was sampled now, at the leader's vehicle time ``time_s``."""
        self._write(mavlink.MAVLink_named_value_int_message(int(round(time_s * 1000)) & 0xFFFFFFFF,
                                                            TICK_NAME.encode(), tick))

    def note_end(self, *, completed: bool) -> None:
        """Record that the formation ended: after its last tick, or cut short."""
        self._note("done" if completed else "stopped")

    def close(self) -> None:
        """Flush and close the file."""
        self.tlog.close()
