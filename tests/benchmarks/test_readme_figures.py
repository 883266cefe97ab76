"""The README's performance figures are the ones docs/performance.md holds, as benchmarks.all wrote it."""
from __future__ import annotations

import re
from pathlib import Path

from benchmarks import all as bench_all

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
PERFORMANCE = ROOT / "docs" / "performance.md"
TABLE_HEADER = "| figure | measured | target |"
NUMBER = re.compile(r"(?<![\d.,])\d[\d,]*(?:\.\d+)?(?![\d])")


def _performance_table() -> list[tuple[str, str]]:
    """(figure, measured) of every row of the table in the README's Performance section."""
    text = README.read_text(encoding="utf-8")
    section = text[text.index("\n## Performance\n"):]
    lines = section[section.index(TABLE_HEADER):].splitlines()[2:]
    rows = []
    for line in lines:
        if not line.startswith("|"):
            break
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        rows.append((cells[0], cells[1]))
    return rows


def _numbers(text: str) -> set[str]:
    return {n.rstrip(",.") for n in NUMBER.findall(text)}


def test_every_measured_figure_of_the_readme_table_is_in_docs_performance():
    doc = _numbers(PERFORMANCE.read_text(encoding="utf-8"))
    rows = _performance_table()
    assert len(rows) >= 5
    missing = {figure: sorted(_numbers(measured) - doc) for figure, measured in rows if _numbers(measured) - doc}
    assert not missing, f"README performance figures not in docs/performance.md: {missing}"


def test_docs_performance_is_as_benchmarks_all_writes_it():
    # Only the tool's intro and sections, each opened by its command, date, machine and load: nothing by hand.
    text = PERFORMANCE.read_text(encoding="utf-8")
    assert bench_all.splice(text, {}) == text
    for name, section in bench_all.sections_of(text).items():
        head = section.splitlines()[0]
        assert re.match(rf"`python -m benchmarks\.{name}[^`]*`: run \d{{4}}-\d\d-\d\d \d\d:\d\d UTC by "
                        r"`python -m benchmarks\.all[^`]*`; .*; load average \(1, 5, 15 min\) .* at the start\.$",
                        head), head
