"""``gcs plot RUN.tlog|METRICS.json --out DIR``: the paper's figures of a finished run.

A ``.json`` file is read as the metrics ``--metrics-json`` wrote; anything else as a
``.tlog`` from ``gcs run --tlog``, replayed first (:mod:`gcs.flight.replay`; ``--scenario`` as there).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from gcs.cli.output import EXIT_FAILED, cannot_write, error


def load_metrics(path: Path, scenario_arg: str | None = None) -> dict[str, Any]:
    """The metrics of a run from its metrics JSON or its ``.tlog``.

    Raises:
        ReplayError, TlogError: the log cannot be replayed; OSError, ValueError: the JSON cannot be read.
    """
    if path.suffix.lower() == ".json":
        metrics = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(metrics, dict):
            raise ValueError(f"{path}: not a metrics file (a JSON object is expected)")
        return metrics
    import asyncio

    from gcs.flight.replay import ReplayError, replay, scenario_of

    result = asyncio.run(replay(path, scenario_of(path, scenario_arg)))
    if result.metrics is None:
        raise ReplayError(f"{path}: no formation tick recorded")
    if result.damage is not None:
        print(f"gcs plot: {result.damage}; plotted up to there", file=sys.stderr)
    return result.metrics


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``gcs plot``."""
    parser = subparsers.add_parser("plot", help="draw the paper's figures of a run (from its .tlog or metrics JSON)",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, metavar="RUN.tlog|METRICS.json", help="the run to draw")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory for the PNG files")
    parser.add_argument("--scenario", help="for a .tlog: packaged scenario name or .toml path (default: the log's)")
    parser.set_defaults(handler=_plot)


def _plot(args: argparse.Namespace) -> int:
    from gcs.flight.replay import ReplayError
    from gcs.record import plots
    from protocol.tlog import TlogError

    try:
        plots.require_matplotlib()
        metrics = load_metrics(args.run, args.scenario)
    except (plots.PlotError, ReplayError, TlogError, ValueError) as exc:
        return error("gcs plot", exc)
    except OSError as exc:
        return error("gcs plot", f"cannot read {args.run}: {exc.strerror or exc}")
    try:
        written = plots.write_figures(metrics, args.out)
    except plots.PlotError as exc:
        return error("gcs plot", f"{args.run}: {exc}")
    except OSError as exc:
        return cannot_write("gcs plot", exc, args.out, code=EXIT_FAILED)
    for path in written:
        print(path)
    return 0
