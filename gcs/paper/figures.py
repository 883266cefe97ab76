"""The report's figures of a case: :func:`gcs.record.plots.write_figures` of its offline run and,
for swarms, ``gathering.png``, the figure :mod:`gcs.record.plots` lacks."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gcs.paper.claims import Group, group_of
from gcs.paper.flight_analysis import FlightSummary, Track
from gcs.paper.runs import CaseRun, ReproduceError
from gcs.record import plots

LOG_TICKS_M = (1, 2, 5, 10, 15, 20, 30, 50, 100, 200, 300, 500, 1000)


def write_case_figures(run: CaseRun, out_dir: Path) -> dict[str, Path]:
    """The paper's figures of the offline run (:func:`gcs.record.plots.write_figures`) and, for swarms,
    ``gathering.png``; by file name."""
    try:
        written = {p.name: p for p in plots.write_figures(run.metrics, out_dir)}
    except plots.PlotError as exc:
        raise ReproduceError(f"{run.case.scenario}: {exc}") from None
    if run.scenario.vehicle_count > 1:
        path = out_dir / "gathering.png"
        gathering_figure(run.metrics, run.summary, group_of(run.case.group)).savefig(path)
        written[path.name] = path
    return written


def gathering_figure(metrics: dict[str, Any], summary: FlightSummary, group: Group) -> Any:
    """Each member's distance to the leader over time, r0^α and r^α marked, with the measured
    gather and settle times (solid) and the paper's (dotted): the figure :mod:`gcs.record.plots` lacks."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter

    track = Track.from_metrics(metrics)
    fig = Figure(figsize=(7.0, 4.5), dpi=plots.DPI, layout="constrained")
    ax = fig.add_subplot()
    leader = track.pos_m[:, track.leader]
    for i in range(track.vehicles):
        if i == track.leader:
            continue
        colour = f"C{(i % 9) + (1 if i % 9 >= 3 else 0)}"  # the member colours of gcs.record.plots
        ax.plot(track.t_s, np.linalg.norm(track.pos_m[:, i] - leader, axis=1), color=colour, linewidth=1,
                label=f"member {i}")
    ax.axhline(metrics["r0_alpha_m"], color="k", linestyle="--", linewidth=1, label="r0α")
    ax.axhline(metrics["r_alpha_m"], color="0.4", linestyle="-.", linewidth=1, label="rα")
    # Cyan and red: no member of gcs.record.plots' palette has them (red is the leader's, who is not drawn).
    marks = [("gathered", summary.gathered_s, group.gather_s, "tab:cyan"),
             ("settled", summary.settled_s, group.settle_s, plots.LEADER_COLOUR)]
    for name, measured, paper, colour in marks:
        if measured is not None:
            ax.axvline(measured, color=colour, linewidth=1.2, label=f"{name} {measured:.0f} s")
        if paper is not None:
            ax.axvline(paper, color=colour, linewidth=1.2, linestyle=":", label=f"paper: {name} ~{paper:g} s")
    ax.set_yscale("log")
    low, high = ax.get_ylim()
    ax.yaxis.set_major_locator(FixedLocator([d for d in LOG_TICKS_M if low <= d <= high]))
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance to the leader (m)")
    ax.set_title(f"members joining the leader, {metrics.get('scenario', '?')} ({metrics.get('model', '?')})")
    ax.legend(fontsize=7, ncol=2, loc="best")
    return fig

