"""Live displays of a flight: the rich dashboard on a terminal, status lines otherwise.

Both follow a :class:`gcs.flight.fleet_view.FlightStatus` from an asyncio task on the flight's own
event loop: every refresh takes a :class:`gcs.flight.fleet_view.FleetSnapshot` and draws it. The
dashboard uses ``rich.live.Live`` with auto-refresh off (rich's refresh thread would read the
flight's objects from another thread) and redraws at ``REFRESH_HZ``.

A frame: the vehicle table (one row per vehicle), below it the fleet panel and, beside it, a
top-down map of the fleet, the target and the obstacles (x east to the right, y north up),
scaled to the space left. A terminal too small for the map gets the table and the panel.

Colours mean something: red is a problem (a vehicle closer than the scenario's safety
distance, a failsafe or unexpected mode, a lost link, an error message, an empty battery),
yellow a warning (a stale link, a low battery, a warning message), green what is expected.
The leader is red on the map, as in the paper's figures. Live tracks (:mod:`gcs.environment`)
are yellow on the map (A an ADS-B aircraft, V a MAVLink vehicle, F a FOLLOW_TARGET sender) with
an arrow for their heading, and listed in the fleet panel with their speed and the age of their
last report (yellow once it is extrapolated for more than ``TRACK_AGE_WARN_S``); a live target
that went quiet shows "LOST: holding" in red.
"""
from __future__ import annotations

import asyncio
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import IO, Literal

from rich.cells import cell_len, set_cell_size
from rich.console import Console, ConsoleOptions, RenderResult
from rich.live import Live
from rich.segment import Segment

from gcs.environment.tracks import TrackView
from gcs.flight.fleet_view import FORMATION_PHASE, FleetObserver, FleetSnapshot, FlightStatus, VehicleRow, status_line
from gcs.record.definitions import DEFAULT_STEADY_WINDOW_S
from protocol.dialect import mavlink
from protocol.track_report import SOURCE_ADSB, SOURCE_FOLLOW_TARGET, SOURCE_GLOBAL_POSITION

REFRESH_HZ = 4.0
STATUS_LINE_INTERVAL_S = 2.0
LINK_STALE_S = 2.5  # wall seconds without a heartbeat (two missed at 1 Hz)
LINK_LOST_S = 5.0  # the ground station's silence timeout
BATTERY_LOW_PCT = 30
BATTERY_CRITICAL_PCT = 15
ALTITUDE_WARNING_M = 1.0
FLEET_PANEL_WIDTH = 52
MIN_MAP_COLS = 24
MIN_MAP_ROWS = 8
MAX_MAP_ROWS = 40
MIN_MAP_SPAN_M = 20.0
TRACK_MARKS = {SOURCE_ADSB: "A", SOURCE_GLOBAL_POSITION: "V", SOURCE_FOLLOW_TARGET: "F"}
TRACK_LABELS = {SOURCE_ADSB: "aircraft", SOURCE_GLOBAL_POSITION: "vehicle", SOURCE_FOLLOW_TARGET: "followed"}
MAX_TRACK_LINES = 4  # tracks listed in the fleet panel (the map shows them all)
TRACK_AGE_WARN_S = 2.0  # a track whose last report is older is shown in yellow: extrapolated
TRACK_MOVING_MPS = 0.2  # slower tracks get no heading arrow
MAP_MARGIN = 0.08
# A terminal cell is about twice as tall as it is wide.
CELL_ASPECT = 2.0

_OK, _WARN, _BAD = "green", "yellow", "bold red"
MIN_MESSAGE_WIDTH = 12
NEIGHBOURS_MAX_WIDTH = 30
ELLIPSIS = "…"

Run = tuple[str, str]
"""A piece of text and its rich style ("" for none)."""
Line = list[Run]


class Frame:
    """Lines of styled runs, drawn as they are: no wrapping, no markup (cheap on the event loop)."""

    def __init__(self, lines: list[Line]) -> None:
        self.lines = lines

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        get_style = console.get_style
        for line in self.lines:
            for text, style in _merged(line):
                yield Segment(text, get_style(style) if style else None)
            yield Segment.line()


def _merged(line: Line) -> Line:
    """Adjacent runs of one style as one run, blanks joined to the run before them (a space shows
    no colour, unless it has a background): rich's cost is per segment."""
    out: Line = []
    for text, style in line:
        if out and (style == out[-1][1] or (not text.strip() and " on " not in out[-1][1])):
            out[-1] = (out[-1][0] + text, out[-1][1])
        else:
            out.append((text, style))
    return out


def _width(line: Line) -> int:
    return sum(cell_len(text) for text, _ in line)


def _fit(line: Line, width: int, justify: Literal["left", "right"] = "left") -> Line:
    """``line`` cut (with an ellipsis) or padded to exactly ``width`` cells."""
    used = _width(line)
    if used <= width:
        pad = (" " * (width - used), "")
        return [pad, *line] if justify == "right" else [*line, pad]
    out: Line = []
    room = width - 1
    for text, style in line:
        size = cell_len(text)
        if size <= room:
            out.append((text, style))
            room -= size
            continue
        if room > 0:
            out.append((set_cell_size(text, room), style))
        break
    out.append((ELLIPSIS, ""))
    return out


def _num(value: float | None, fmt: str = ".1f") -> str:
    return "-" if value is None else format(value, fmt)


def _link_cell(row: VehicleRow) -> Line:
    age = row.heartbeat_age_s
    if age is None:
        return [("no heartbeat", _BAD)]
    loss = row.loss_pct
    cell = [(f"{age:4.1f}s", _BAD if age > LINK_LOST_S else _WARN if age > LINK_STALE_S else _OK),
            (f" {_num(row.message_rate_hz, '.0f'):>4}/s ", ""),
            (f"{_num(loss, '.0f'):>2}%", _WARN if loss is not None and loss >= 5 else "")]
    if row.dropped:  # someone else speaks for it, or it says the impossible: worth a look, not an alarm
        cell.append((f" {row.dropped} dropped", _WARN))
    return cell


def _battery_cell(row: VehicleRow) -> Line:
    if row.battery_pct is None:
        return [("-", "")]
    pct = row.battery_pct
    volts = f" {row.battery_v:.1f}V" if row.battery_v is not None else ""
    return [(f"{pct:3d}%{volts}", _BAD if pct < BATTERY_CRITICAL_PCT else _WARN if pct < BATTERY_LOW_PCT else "")]


def _distance_cell(distance_m: float | None, safety_m: float) -> Line:
    if distance_m is None:
        return [("-", "")]
    return [(f"{distance_m:.1f}", _BAD if distance_m < safety_m else "")]


def _neighbours_cell(row: VehicleRow, safety_m: float) -> Line:
    if not row.neighbours:
        return [("-", "dim")]
    line: Line = []
    for k, (label, d) in enumerate(row.neighbours):
        line.append(((" " if k else "") + f"{label}:{d:.1f}", _BAD if d < safety_m else ""))
    return line


def _statustext_cell(row: VehicleRow) -> Line:
    severity = row.statustext_severity
    style = ("" if severity is None else _BAD if severity <= mavlink.MAV_SEVERITY_ERROR
             else _WARN if severity == mavlink.MAV_SEVERITY_WARNING else "")
    return [("".join(c for c in row.statustext if c.isprintable()), style)]


@dataclass(frozen=True)
class _Column:
    """One table column: header, cells, and how readily it is dropped on a narrow terminal."""

    header: str
    priority: int  # lower: kept longer
    cells: list[Line]
    justify: Literal["left", "right"] = "left"
    max_width: int | None = None

    @cached_property
    def width(self) -> int:
        natural = max([len(self.header), *(_width(cell) for cell in self.cells)])
        return natural if self.max_width is None else min(natural, self.max_width)


def _columns(snapshot: FleetSnapshot) -> list[_Column]:
    s = snapshot
    rows = s.vehicles
    formation = s.phase == FORMATION_PHASE

    def altitude(row: VehicleRow) -> Line:
        alt = row.altitude_error_m
        warn = formation and alt is not None and abs(alt) > ALTITUDE_WARNING_M
        return [(_num(alt, "+.1f"), _WARN if warn else "")]

    def position(row: VehicleRow) -> Line:
        p = row.pos_m
        return [("-" if p is None else f"{p[0]:.1f} {p[1]:.1f} {p[2]:.1f}", "")]

    def mode(row: VehicleRow) -> Line:
        return [(row.mode, _BAD if row.mode_alert else _OK if formation else "")]

    return [
        _Column("sys", 0, [[(r.label, "bold red" if r.leader else "bold")] for r in rows], "right"),
        _Column("autopilot", 12, [[(r.autopilot, "")] for r in rows]),
        _Column("role", 8, [[("leader", "red")] if r.leader and not r.lost else
                            [("lost", _BAD)] if r.lost else [("member", "")] for r in rows]),
        _Column("mode", 1, [mode(r) for r in rows]),
        _Column("armed", 6, [[("yes", _OK)] if r.armed else [("no", "dim")] for r in rows]),
        _Column("landed", 11, [[(r.landed, "")] for r in rows]),
        _Column("x y z m", 2, [position(r) for r in rows], "right"),
        _Column("speed", 9, [[(_num(r.speed_mps), "")] for r in rows], "right"),
        _Column("alt err", 7, [altitude(r) for r in rows], "right"),
        _Column("to leader", 5, [_distance_cell(r.leader_distance_m, s.safety_distance_m) for r in rows], "right"),
        _Column("neighbours m", 4, [_neighbours_cell(r, s.safety_distance_m) for r in rows],
                max_width=NEIGHBOURS_MAX_WIDTH),
        _Column("link hb/rate/loss/drops", 3, [_link_cell(r) for r in rows]),
        _Column("battery", 10, [_battery_cell(r) for r in rows]),
    ]


def vehicle_table(snapshot: FleetSnapshot, *, width: int) -> list[Line]:
    """The vehicle table as lines of at most ``width`` cells: a header, a rule, one row per vehicle.

    Columns that do not fit are left out, least important first; the last message gets
    what width is left.
    """
    columns = _columns(snapshot)
    kept: set[int] = set()
    used = 0
    for k in sorted(range(len(columns)), key=lambda k: columns[k].priority):
        need = columns[k].width + (1 if kept else 0)
        if used + need <= width:
            kept.add(k)
            used += need
    chosen = [columns[k] for k in sorted(kept)]
    spare = width - used - 1
    if spare >= MIN_MESSAGE_WIDTH:
        chosen.append(_Column("last message", 13, [_statustext_cell(r) for r in snapshot.vehicles],
                              max_width=spare))
    widths = [c.width for c in chosen]
    header = " ".join(c.header.rjust(w) if c.justify == "right" else c.header.ljust(w)
                      for c, w in zip(chosen, widths))
    lines: list[Line] = [[(header, "bold")], [("─" * len(header), "dim")]]
    for i, row in enumerate(snapshot.vehicles):
        line: Line = []
        for k, (column, w) in enumerate(zip(chosen, widths)):
            if k:
                line.append((" ", ""))
            line += _fit(column.cells[i], w, column.justify)
        if row.active is False:  # an inactive vehicle's row is dimmed
            line = [(text, f"{style} dim" if style else "dim") for text, style in line]
        lines.append(line)
    return lines


def _boxed(lines: list[Line], *, width: int, title: str) -> list[Line]:
    """``lines`` in a rounded box ``width`` cells wide (content width − 4), titled."""
    inner = width - 4
    title = set_cell_size(title, min(cell_len(title), max(inner - 2, 0)))
    out: list[Line] = [[("╭─ ", "dim"), (title, "bold"), (" " + "─" * (width - 5 - cell_len(title)) + "╮", "dim")]]
    for line in lines:
        out.append([("│ ", "dim"), *_fit(line, inner), (" │", "dim")])
    out.append([("╰" + "─" * (width - 2) + "╯", "dim")])
    return out


def fleet_panel(snapshot: FleetSnapshot) -> list[Line]:
    """The fleet as a whole, boxed: time and speed-up, target, closest distances so far, settling, setpoints."""
    s = snapshot

    def line(label: str, *value: Run) -> Line:
        return [(f"{label:<11}", "bold"), *value]

    speedup = f"  {s.speedup:.1f}x" if s.speedup is not None else ""
    lines = [line("phase", (s.phase, "")),
             line("time", (f"t {_num(s.formation_time_s)} s (vehicle {_num(s.vehicle_time_s)} s){speedup}", ""))]
    if s.target_m is not None:
        x, y, z = s.target_m
        if s.target_lost:
            lines.append(line("target", ("LOST: the leader holds", _BAD)))
        else:
            lines.append(line("target", (f"{x:.1f} {y:.1f} {z:.1f} m, leader {_num(s.leader_target_m)} m", "")))
    for track in s.tracks[:MAX_TRACK_LINES]:
        lines.append(line(TRACK_LABELS.get(track.source, track.source),
                          (_track_text(track), _WARN if track.age_s > TRACK_AGE_WARN_S else "")))
    lines.append(line("min pair", *_distance_cell(s.min_pair_m, s.safety_distance_m),
                      (f" m (safety {s.safety_distance_m:g} m)", "")))
    if s.obstacles_m:
        lines.append(line("min obst.", *_distance_cell(s.min_obstacle_m, s.obstacle_clearance_m),
                          (f" m (clearance {s.obstacle_clearance_m:g} m)", "")))
    steady = ("-", "") if s.steady is None else ("yes", _OK) if s.steady else ("not yet", _WARN)
    lines.append(line(f"steady ({DEFAULT_STEADY_WINDOW_S:g} s)", steady))
    lines.append(line("setpoints", (f"{_num(s.setpoint_rate_hz)} Hz per vehicle", "")))
    return _boxed(lines, width=FLEET_PANEL_WIDTH, title=s.scenario)


def _track_text(track: TrackView) -> str:
    """One track: who (ICAO address in hex, or system id), how fast, how old its last report is (the map
    shows where)."""
    name = f"{track.ident:06X}" if track.source == SOURCE_ADSB else f"sys {track.ident}"
    callsign = f" {track.callsign}" if track.callsign else ""
    return f"{name}{callsign} {math.hypot(*track.vel_mps[:2]):.1f} m/s, age {track.age_s:.1f} s"


def _arrow(vx: float, vy: float) -> str:
    """The arrow of the heading (x east, y north) among eight."""
    return "→↗↑↖←↙↓↘"[round(math.atan2(vy, vx) / (math.pi / 4)) % 8]


def fleet_map(snapshot: FleetSnapshot, *, cols: int, rows: int) -> list[Line]:
    """``rows`` lines of ``cols`` cells, top-down (north up): L the leader, the last character of
    each member's label, X the target, O obstacles with their clearance ring; a legend last."""
    s = snapshot
    grid_rows = rows - 1
    vehicles = [(r, r.pos_m) for r in s.vehicles if r.pos_m is not None]
    points = [(p[0], p[1]) for _, p in vehicles] + [(o[0], o[1]) for o in s.obstacles_m]
    if s.target_m is not None:
        points.append((s.target_m[0], s.target_m[1]))
    if not points or grid_rows < 1 or cols < 2:
        return [[("no positions yet", "dim")]]
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    span_x = max(max(xs) - min(xs), MIN_MAP_SPAN_M) * (1 + 2 * MAP_MARGIN)
    span_y = max(max(ys) - min(ys), MIN_MAP_SPAN_M) * (1 + 2 * MAP_MARGIN)
    m_per_col = max(span_x / max(cols - 1, 1), span_y / (CELL_ASPECT * max(grid_rows - 1, 1)))
    m_per_row = CELL_ASPECT * m_per_col
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    marks: dict[tuple[int, int], Run] = {}

    def put(x: float, y: float, char: str, style: str) -> None:
        c = round((x - cx) / m_per_col + (cols - 1) / 2)
        r = round((cy - y) / m_per_row + (grid_rows - 1) / 2)
        if 0 <= r < grid_rows and 0 <= c < cols:
            marks[(r, c)] = (char, style)

    clearance = s.obstacle_clearance_m
    if clearance / m_per_col >= 1.5:
        steps = max(12, int(2 * math.pi * clearance / m_per_col))
        for ox, oy, _ in s.obstacles_m:
            for k in range(steps):
                a = 2 * math.pi * k / steps
                put(ox + clearance * math.cos(a), oy + clearance * math.sin(a), "·", "magenta")
    for ox, oy, _ in s.obstacles_m:
        put(ox, oy, "O", "bold magenta")
    for track in s.tracks:
        x, y, _ = track.pos_m
        vx, vy, _ = track.vel_mps
        if math.hypot(vx, vy) > TRACK_MOVING_MPS:
            put(x + vx / math.hypot(vx, vy) * m_per_col, y + vy / math.hypot(vx, vy) * m_per_row,
                _arrow(vx, vy), "yellow")
        put(x, y, TRACK_MARKS.get(track.source, "T"), "bold yellow")
    if s.target_m is not None:
        put(s.target_m[0], s.target_m[1], "X", "bold green")
    for row, (x, y, _) in vehicles:
        too_close = any(d < s.safety_distance_m for _, d in row.neighbours)
        base = "bold red" if row.leader else "bold cyan"
        put(x, y, "L" if row.leader else row.label[-1], "bold white on red" if too_close else base)
    lines: list[Line] = []
    for r in range(grid_rows):
        line: Line = []
        column = 0
        for c in sorted(c for (rr, c) in marks if rr == r):
            if c > column:
                line.append((" " * (c - column), ""))
            line.append(marks[(r, c)])
            column = c + 1
        line.append((" " * (cols - column), ""))
        lines.append(line)
    legend = "L leader  X target  O obstacle" + ("  A aircraft  V vehicle (arrow: heading)" if s.tracks else "")
    lines.append([(f"{legend}  {m_per_col:.3g} m/col", "dim")])
    return lines


def render_dashboard(snapshot: FleetSnapshot, *, width: int, height: int) -> Frame:
    """One frame for a ``width`` x ``height`` terminal; the map only where it fits."""
    lines = vehicle_table(snapshot, width=width)
    panel = fleet_panel(snapshot)
    map_cols = width - FLEET_PANEL_WIDTH - 1 - 4  # a space between, its box
    map_rows = min(MAX_MAP_ROWS, height - len(lines) - 2)
    if map_cols < MIN_MAP_COLS or map_rows < MIN_MAP_ROWS:
        return Frame(lines + panel)
    boxed_map = _boxed(fleet_map(snapshot, cols=map_cols, rows=map_rows), width=map_cols + 4, title="map (north up)")
    blank: Line = [(" " * FLEET_PANEL_WIDTH, "")]
    for k, right in enumerate(boxed_map):
        lines.append([*(panel[k] if k < len(panel) else blank), (" ", ""), *right])
    return Frame(lines)


class Dashboard:
    """The rich dashboard on a terminal, redrawn from the event loop.

    Args:
        console: where to draw (default: a new stdout console).
        refresh_hz: frames per second of wall time.
        clock: the clock the observer measures rates against (a replay passes its own).
    """

    def __init__(self, console: Console | None = None, *, refresh_hz: float = REFRESH_HZ,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.console = console if console is not None else Console()
        self.period_s = 1.0 / refresh_hz
        self.clock = clock

    def frame(self, snapshot: FleetSnapshot) -> Frame:
        """The frame for ``snapshot`` at the console's current size."""
        width, height = self.console.size
        return render_dashboard(snapshot, width=width, height=height - 1)

    async def follow(self, status: FlightStatus) -> None:
        """Draw ``status`` every refresh period until cancelled; the last frame stays on screen."""
        observer = FleetObserver(clock=self.clock)
        with Live(console=self.console, auto_refresh=False, redirect_stdout=False, redirect_stderr=True,
                  vertical_overflow="crop") as live:
            try:
                while True:
                    live.update(self.frame(observer.snapshot(status)), refresh=True)
                    await asyncio.sleep(self.period_s)
            finally:
                live.update(self.frame(observer.snapshot(status)), refresh=True)


class StatusLines:
    """A status line every ``interval_s`` on a stream that is not a terminal (a log), when it changes."""

    def __init__(self, stream: IO[str] | None = None, *, interval_s: float = STATUS_LINE_INTERVAL_S) -> None:
        self.stream = stream if stream is not None else sys.stdout
        self.interval_s = interval_s

    async def follow(self, status: FlightStatus) -> None:
        """Write a line whenever the status line changed, checked every interval, until cancelled."""
        observer = FleetObserver()
        last = ""
        while True:
            line = status_line(observer.snapshot(status))
            if line != last:
                print(line, file=self.stream, flush=True)
                last = line
            await asyncio.sleep(self.interval_s)
