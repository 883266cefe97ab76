"""A study file (``gcs sweep SPEC.toml``): a base scenario and the axes along which to vary it.

Schema (paths relative to the study file)::

    scenario = "paper-three-continuous"   # required: packaged name or path of a .toml scenario
    model = "point-mass"                  # optional: point-mass (default) or quadrotor
    duration_s = 300.0                    # optional: each flight's length (default: the scenario's)
    table = "study.csv"                   # optional: the results (default: SPEC's name, .csv, beside it)

    [grid]                                # optional: every combination of these values
    "field.k4" = [0.05, 0.1, 0.2]
    "target.speed_mps" = [0.18, 0.36]

    [random]                              # optional: this many samples for every grid point
    samples = 10
    seed = 1                              # the draws repeat for the same seed
    [random.axes]
    "field.k_lt" = { low = 0.5, high = 1.5 }   # uniform
    "fleet.seed" = { choices = [1, 2, 3] }     # one of these, equally likely

Axes: ``field.NAME`` (any :class:`~gcs.formation.potential.FieldParams` attribute, eq. (2)-(23)),
``target.speed_mps`` (a constant-velocity target's speed, same direction), ``fleet.size`` (the
base becomes :func:`~gcs.study.variants.jittered_swarm` of that many vehicles) and
``fleet.seed`` (its jitter seed). A point is the set of values of every axis; its key, a hash
of them, names its row in the table, so a study resumes by key whatever the order.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from gcs.defaults import MODELS, Model
from gcs.formation.potential import FieldParams, InvalidFieldParams
from gcs.scenarios.scenario import Scenario, ScenarioError, load_scenario
from gcs.study.variants import DEFAULT_SEED, VariantError, jittered_swarm, with_field, with_target_speed

DEFAULT_STUDY_MODEL: Model = "point-mass"
_FIELD_NAMES = {f.name for f in fields(FieldParams)}
_FLEET_AXES = ("fleet.size", "fleet.seed")
_OTHER_AXES = ("target.speed_mps", *_FLEET_AXES)
_KNOWN = ("scenario", "model", "duration_s", "table", "grid", "random")


class StudyError(ValueError):
    """A study file or one of its points cannot be used; the message is one line."""


@dataclass(frozen=True, kw_only=True)
class StudyPoint:
    """One flight of a study: the value of every axis, and the key that names it."""

    params: dict[str, Any]

    @property
    def key(self) -> str:
        """12 hex digits of the SHA-1 of the parameters as canonical JSON."""
        text = json.dumps(self.params, sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(text.encode()).hexdigest()[:12]


@dataclass(frozen=True, kw_only=True, eq=False)
class StudySpec:
    """A parsed study file.

    Attributes:
        source: the file it was read from.
        base: the base scenario.
        model: the vehicle model of every flight.
        duration_s: each flight's length, s (None: the scenario's).
        table: where the results go.
        axes: axis names in table order (grid axes, then random axes).
        points: every flight, in order (the grid's product, each with its random samples).
    """

    source: str
    base: Scenario
    model: Model
    duration_s: float | None
    table: Path
    axes: tuple[str, ...]
    points: tuple[StudyPoint, ...]


def _check_axis(source: str, where: str, axis: str) -> None:
    if axis.startswith("field."):
        if axis.removeprefix("field.") not in _FIELD_NAMES:
            raise StudyError(f"{source}: {where}: unknown axis {axis!r}; field axes are "
                             f"{', '.join('field.' + n for n in sorted(_FIELD_NAMES))}")
    elif axis not in _OTHER_AXES:
        raise StudyError(f"{source}: {where}: unknown axis {axis!r}; axes are field.NAME, {', '.join(_OTHER_AXES)}")


def _scalar(value: Any) -> bool:
    return isinstance(value, str) or (isinstance(value, (int, float)) and not isinstance(value, bool)
                                      and math.isfinite(value))


def _grid(source: str, table: Any) -> dict[str, list[Any]]:
    if not isinstance(table, dict):
        raise StudyError(f"{source}: [grid] must be a table of axis = [values], got {table!r}")
    grid = {}
    for axis, values in table.items():
        _check_axis(source, "[grid]", axis)
        if not isinstance(values, list) or not values or not all(_scalar(v) for v in values):
            raise StudyError(f"{source}: [grid] {axis!r} must be a non-empty list of numbers or strings, got {values!r}")
        grid[axis] = values
    return grid


def _draws(source: str, table: Any) -> tuple[int, int, dict[str, dict[str, Any]]]:
    if not isinstance(table, dict):
        raise StudyError(f"{source}: [random] must be a table, got {table!r}")
    unknown = sorted(set(table) - {"samples", "seed", "axes"})
    if unknown:
        raise StudyError(f"{source}: [random] {unknown[0]!r} is not a known setting (known: axes, samples, seed)")
    samples, seed, axes = table.get("samples"), table.get("seed", DEFAULT_SEED), table.get("axes", {})
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise StudyError(f"{source}: [random] samples must be a positive integer, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise StudyError(f"{source}: [random] seed must be an integer, got {seed!r}")
    if not isinstance(axes, dict) or not axes:
        raise StudyError(f"{source}: [random.axes] must name at least one axis")
    for axis, draw in axes.items():
        _check_axis(source, "[random.axes]", axis)
        uniform = isinstance(draw, dict) and set(draw) == {"low", "high"} and all(
            _scalar(draw[k]) and not isinstance(draw[k], str) for k in draw) and draw["low"] < draw["high"]
        choices = isinstance(draw, dict) and set(draw) == {"choices"} and isinstance(draw["choices"], list) \
            and draw["choices"] and all(_scalar(v) for v in draw["choices"])
        if not (uniform or choices):
            raise StudyError(f"{source}: [random.axes] {axis!r} must be {{ low = A, high = B }} with A < B or "
                             f"{{ choices = [...] }}, got {draw!r}")
    return samples, seed, axes


def _random_values(samples: int, seed: int, axes: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(samples):
        row = {}
        for axis, draw in axes.items():
            if "choices" in draw:
                row[axis] = draw["choices"][int(rng.integers(len(draw["choices"])))]
            else:
                row[axis] = float(rng.uniform(draw["low"], draw["high"]))
        rows.append(row)
    return rows


def point_scenario(base: Scenario, point: StudyPoint) -> Scenario:
    """``base`` varied as ``point`` says, named after the base and the point's key.

    Raises:
        StudyError: a value the scenario cannot take (one line, naming the axis).
    """
    params = point.params
    name = f"{base.name}-{point.key}"
    try:
        scenario = base
        if "fleet.size" in params:
            scenario = jittered_swarm(int(params["fleet.size"]), seed=int(params.get("fleet.seed", DEFAULT_SEED)),
                                      far_field=base.field.far_field, duration_s=base.duration_s)
        changes = {axis.removeprefix("field."): value for axis, value in params.items() if axis.startswith("field.")}
        if changes:
            scenario = with_field(scenario, name=name, **changes)
        if "target.speed_mps" in params:
            scenario = with_target_speed(scenario, float(params["target.speed_mps"]), name=name)
    except (InvalidFieldParams, VariantError, ScenarioError, TypeError) as exc:
        raise StudyError(f"point {point.key} ({json.dumps(params)}): {exc}") from None
    return replace(scenario, name=name)


def load_study(path: Path) -> StudySpec:
    """Read and check the study file at ``path``: every point's scenario is built once here,
    so a bad value fails before any flight.

    Raises:
        StudyError: unreadable file, bad TOML, unknown setting or axis, or a point that cannot be flown.
    """
    source = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise StudyError(f"{source}: cannot read study file: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{source}: invalid TOML: {' '.join(str(exc).split())}") from None
    unknown = sorted(set(data) - set(_KNOWN))
    if unknown:
        raise StudyError(f"{source}: {unknown[0]!r} is not a known setting (known: {', '.join(_KNOWN)})")
    if not isinstance(data.get("scenario"), str):
        raise StudyError(f"{source}: 'scenario' (a packaged name or a path) is required")
    scenario_ref = data["scenario"]
    if scenario_ref.endswith(".toml") or "/" in scenario_ref:
        scenario_ref = str(path.parent / scenario_ref)
    try:
        base = load_scenario(scenario_ref)
    except ScenarioError as exc:
        raise StudyError(f"{source}: scenario: {exc}") from None
    model = data.get("model", DEFAULT_STUDY_MODEL)
    if model not in MODELS:
        raise StudyError(f"{source}: model must be one of {', '.join(MODELS)}, got {model!r}")
    duration = data.get("duration_s")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float))
                                 or not math.isfinite(duration) or duration <= 0):
        raise StudyError(f"{source}: duration_s must be a positive number of seconds, got {duration!r}")
    table = data.get("table", path.with_suffix(".csv").name)
    if not isinstance(table, str) or not table:
        raise StudyError(f"{source}: table must be a file name, got {table!r}")
    grid = _grid(source, data.get("grid", {}))
    samples, seed, draws = _draws(source, data["random"]) if "random" in data else (1, DEFAULT_SEED, {})
    overlap = sorted(set(grid) & set(draws))
    if overlap:
        raise StudyError(f"{source}: axis {overlap[0]!r} is both in [grid] and [random.axes]")
    axes = (*grid, *draws)
    if not axes:
        raise StudyError(f"{source}: a study needs at least one axis in [grid] or [random.axes]")
    if "fleet.seed" in axes and "fleet.size" not in axes:
        raise StudyError(f"{source}: axis 'fleet.seed' needs 'fleet.size' (it seeds the jittered swarm's layout)")
    random_rows = _random_values(samples, seed, draws) if draws else [{}]
    points = tuple(StudyPoint(params={**dict(zip(grid, combo)), **row})
                   for combo in itertools.product(*grid.values()) for row in random_rows)
    keys = [p.key for p in points]
    if len(set(keys)) != len(keys):
        raise StudyError(f"{source}: two points have the same values (a repeated grid value or random draw)")
    for point in points:
        point_scenario(base, point)
    return StudySpec(source=source, base=base, model=model, duration_s=None if duration is None else float(duration),
                     table=path.parent / table, axes=axes, points=points)
