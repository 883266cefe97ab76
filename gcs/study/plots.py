"""Summary plots of a study table: each numeric axis against the metrics a formation is judged by.

One PNG per axis (``DIR/<axis>.png``): the closest pair (safety distance marked), the closest
obstacle (clearance marked), the settling time and the leader's final distance to the target,
each flight a dot, red where its verdict failed. matplotlib's object-oriented API only.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from gcs.record.plots import DPI, require_matplotlib

PANELS = (("min_pair_distance_m", "closest pair, m", "safety_distance_m"),
          ("min_obstacle_distance_m", "closest obstacle, m", "min_obstacle_clearance_m"),
          ("formation_settled_time_s", "formation settled at, s", None),
          ("leader_target_distance_final_m", "leader to target at the end, m", None))


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def plot_study(table: Path, axes: tuple[str, ...], out_dir: Path) -> list[Path]:
    """Draw one figure per numeric axis of the study in ``table``; returns the files written.

    Raises:
        PlotError: no matplotlib.
        OSError: ``out_dir`` cannot be written.
    """
    require_matplotlib()
    from matplotlib.figure import Figure
    with table.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for axis in axes:
        x = [_number(row[axis]) for row in rows]
        if not rows or all(math.isnan(v) for v in x):
            continue  # a string axis (far_field): the table says it better
        failed = [row["verdict_passed"] == "False" for row in rows]
        figure = Figure(figsize=(10, 7), dpi=DPI)
        for k, (column, label, limit) in enumerate(PANELS):
            ax = figure.add_subplot(2, 2, k + 1)
            y = [_number(row.get(column, "")) for row in rows]
            ax.scatter([a for a, f in zip(x, failed) if not f], [b for b, f in zip(y, failed) if not f],
                       s=14, color="tab:blue", label="verdict passed")
            ax.scatter([a for a, f in zip(x, failed) if f], [b for b, f in zip(y, failed) if f],
                       s=14, color="tab:red", label="verdict failed")
            missing = sum(math.isnan(b) for b in y)
            if missing:  # no value: e.g. a formation that never settled within the flight
                ax.text(0.02, 0.95, f"{missing} of {len(y)} flights: none", transform=ax.transAxes, fontsize=8,
                        verticalalignment="top")
            if limit is not None and rows and rows[0].get(limit):
                ax.axhline(_number(rows[0][limit]), color="grey", linestyle="--", linewidth=1)
            ax.set_xlabel(axis)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        figure.axes[0].legend(fontsize=8)
        figure.suptitle(f"{table.name}: {len(rows)} flights against {axis}")
        figure.tight_layout()
        path = out_dir / f"{axis}.png"
        figure.savefig(path)
        written.append(path)
    return written
