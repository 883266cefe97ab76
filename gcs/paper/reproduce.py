"""Reproduce section VI of Dang & Horn and write ``docs/paper-reproduction.md`` (``gcs reproduce``).

One command (``gcs reproduce --out docs/``, :mod:`gcs.cli.reproduce`) flies every
paper scenario offline on the full quadrotor model, again as point masses (to show the sweeps
may use them), and over MAVLink loopback, adds the scenario variants that make a failing claim
hold and runs the sensitivity sweeps (:mod:`gcs.paper.runs`); judges each run against the
paper's claims (:mod:`gcs.paper.claims`, :mod:`gcs.paper.verdicts`); draws the figures
(:mod:`gcs.paper.figures`) and writes the report (:mod:`gcs.paper.render`). Every number in the
report is computed by the run that generated it.
"""
from __future__ import annotations

import time
from collections.abc import Callable

from gcs.defaults import DOC_NAME, FIGURES_DIR
from gcs.paper.figures import write_case_figures
from gcs.paper.render import render
from gcs.paper.runs import ReproduceConfig, ReproduceError, Reproduction, fly_reproduction
from gcs.record import plots


def reproduce(config: ReproduceConfig, *, progress: Callable[[str], None] = lambda message: None) -> Reproduction:
    """Fly every case of :data:`~gcs.paper.claims.CASES` and the sweeps, draw the figures and write the report.

    Returns the :class:`~gcs.paper.runs.Reproduction`; the report is at ``config.out_dir / DOC_NAME``.

    Raises:
        ReproduceError: a scenario cannot be flown, or matplotlib is missing for the figures.
        OSError: the report or a figure cannot be written.
    """
    if config.figures:
        try:
            plots.require_matplotlib()
        except plots.PlotError as exc:
            raise ReproduceError(str(exc)) from None
    wall0 = time.perf_counter()
    reproduction = fly_reproduction(config, progress=progress)
    config.out_dir.mkdir(parents=True, exist_ok=True)
    if config.figures:
        progress("figures")
        for run in reproduction.runs:
            run.figures = write_case_figures(run, config.out_dir / FIGURES_DIR / run.case.scenario)
    reproduction.total_wall_s = time.perf_counter() - wall0
    (config.out_dir / DOC_NAME).write_text(render(reproduction), encoding="utf-8")
    return reproduction

