"""A study's results: one CSV row per flight, written as each lands, so an interrupted study keeps
what it flew and a second run of the same study flies only the rest.

Columns: ``point`` (the point's key), the study's axes, then every scalar metric of the
flight (:mod:`gcs.record.metrics`; the trajectory, events and per-pair tables stay out),
``verdict_passed`` and ``verdict_failed`` (the failed checks of :mod:`gcs.record.verdict`,
``;``-separated) and ``wall_time_s`` (the flight's own).
"""
from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.study.runner import Flown


class TableError(ValueError):
    """The table cannot be read, written, or belongs to another study; one line."""


def row_of(flown: Flown, params: dict[str, Any]) -> dict[str, Any]:
    """The table row of one flight."""
    metrics = flown.metrics
    row: dict[str, Any] = {"point": flown.key, **params}
    for name, value in metrics.items():
        if name not in row and name != "verdict" and (value is None or isinstance(value, (str, int, float, bool))):
            row[name] = value
    verdict = metrics["verdict"]
    row.update(verdict_passed=verdict["passed"], verdict_failed=";".join(verdict["failed"]),
               wall_time_s=flown.wall_time_s)
    return row


def read_done(path: Path, *, axes: Sequence[str], keys: set[str]) -> list[dict[str, str]]:
    """The rows already in ``path`` (none if it does not exist).

    Raises:
        TableError: unreadable, its columns are not this study's axes, or it holds points this study has not.
    """
    if not path.exists():
        return []
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames or []
            rows = list(reader)
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise TableError(f"{path}: cannot read the study table: {exc}") from None
    if list(header[1:1 + len(axes)]) != list(axes) or header[:1] != ["point"]:
        raise TableError(f"{path}: its columns ({', '.join(header[:1 + len(axes)])}) are not this study's "
                         f"(point, {', '.join(axes)}); write to another table")
    foreign = [row["point"] for row in rows if row.get("point") not in keys]
    if foreign:
        raise TableError(f"{path}: {len(foreign)} row(s) are not points of this study (first {foreign[0]!r}); "
                         "write to another table")
    return rows


class TableWriter:
    """Appends rows to the table at ``path``, writing the header before the first."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._columns: list[str] | None = None
        if path.exists() and path.stat().st_size > 0:
            with path.open(newline="", encoding="utf-8") as handle:
                self._columns = next(csv.reader(handle), None)

    def append(self, row: dict[str, Any]) -> None:
        """Write ``row`` and flush it to disk.

        Raises:
            TableError: the file cannot be written, or the row's columns differ from the table's.
        """
        try:
            new = self._columns is None
            if new:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._columns = list(row)
            elif list(row) != self._columns:
                raise TableError(f"{self.path}: a flight's columns ({', '.join(row)}) differ from the table's "
                                 f"({', '.join(self._columns)})")
            with self.path.open("a", newline="", encoding="utf-8") as handle:
                writer = csv.DictWriter(handle, fieldnames=self._columns)
                if new:
                    writer.writeheader()
                writer.writerow({k: "" if v is None else v for k, v in row.items()})
        except OSError as exc:
            raise TableError(f"{self.path}: cannot write the study table: {exc.strerror or exc}") from None
