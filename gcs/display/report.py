"""End-of-run summaries: a title line, then the metrics in a rich table.

The title is printed as plain text (one line, never wrapped, easy to grep); the table
marks a closest pair under the safety distance or a closest obstacle under the clearance red.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from gcs.scenarios.scenario import Scenario


def _value(value: float | None, unit: str) -> str:
    return "n/a" if value is None else f"{value:.2f} {unit}"


def _limited(value: float | None, limit: float) -> Text:
    if value is None:
        return Text("n/a")
    return Text(f"{value:.2f} m", style="bold red" if value < limit else "green")


def metrics_table(metrics: dict[str, Any], scenario: Scenario, *,
                  extra_rows: Sequence[tuple[str, str]] = ()) -> Table:
    """The metrics of a run (see :mod:`gcs.record.metrics`) against the scenario's limits, plus ``extra_rows``."""
    m = metrics
    table = Table(show_header=True, header_style="bold", show_edge=False, pad_edge=False)
    table.add_column("metric", no_wrap=True)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_column("limit", no_wrap=True, style="dim")
    table.add_row("leader-target distance at the end", _value(m["leader_target_distance_final_m"], "m"), "")
    table.add_row("closest pair", _limited(m["min_pair_distance_m"], scenario.safety_distance_m),
                  f"safety {scenario.safety_distance_m:g} m")
    table.add_row("closest obstacle", _limited(m["min_obstacle_distance_m"], scenario.min_obstacle_clearance_m),
                  f"clearance {scenario.min_obstacle_clearance_m:g} m")
    settled = m["formation_settled_time_s"]
    table.add_row("formation settled at", "never" if settled is None and m["vehicles"] > 1 else _value(settled, "s"),
                  f"{m['settle_band_m']:g} m band, held ≥ {m['settle_hold_s']:g} s" if "settle_hold_s" in m else "")
    table.add_row("max altitude error after reaching z_d", _value(m["max_altitude_error_m"], "m"), "")
    table.add_row("max tilt", _value(m["max_tilt_deg"], "deg"), "")
    for name, value in extra_rows:
        table.add_row(name, value, "")
    verdict = m.get("verdict")
    if verdict is not None:
        held = Text("passed", style="green") if verdict["passed"] else Text("failed", style="bold red")
        table.add_row("verdict", held, f"{len(verdict['checks']) - len(verdict['failed'])} of "
                                       f"{len(verdict['checks'])} checks held")
    return table


def mavlink_rows(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    """The rows a MAVLink run adds: setpoints, position reports, vehicles released to their pilot."""
    rows = [("setpoints sent", str(metrics["setpoints_sent"])),
            ("position reports", str(metrics["telemetry_received"]))]
    rows += [(f"{name} released", reason) for name, reason in metrics.get("released", {}).items()]
    return rows


def print_summary(title: str, metrics: dict[str, Any], scenario: Scenario, *,
                  extra_rows: Sequence[tuple[str, str]] = (), console: Console | None = None) -> None:
    """Print ``title`` and the metrics table to ``console`` (default: stdout)."""
    console = console if console is not None else Console()
    console.print(title, soft_wrap=True, markup=False, highlight=False)
    console.print(metrics_table(metrics, scenario, extra_rows=extra_rows))
