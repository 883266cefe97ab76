"""``benchmarks.all`` writes docs/performance.md: a section run alone is spliced in, the others kept."""
from __future__ import annotations

import argparse
import importlib
import re

from benchmarks import all as bench_all
from benchmarks.common import Table


def _section(name: str, value: str, stamp: str) -> str:
    table = Table(f"{name} table", ["figure"], [[value]], [f"a note on {name}"])
    return bench_all.section(name, (), [table], ran="python -m benchmarks.all", stamp=stamp, header="a machine",
                             load="1.0 / 1.0 / 1.0 on 2 cores")


def test_splice_replaces_only_the_sections_run_and_keeps_the_order():
    old = bench_all.splice("", {name: _section(name, str(k), "day 1")
                                for k, name in enumerate(("speedup", "offline", "physics"))})
    new = bench_all.splice(old, {"offline": _section("offline", "20", "day 2")})
    sections = bench_all.sections_of(new)
    assert list(sections) == ["physics", "offline", "speedup"]
    assert sections["physics"] == bench_all.sections_of(old)["physics"]
    assert sections["speedup"] == bench_all.sections_of(old)["speedup"]
    assert "| 20 |" in sections["offline"] and "day 2" in sections["offline"] and "day 1" not in sections["offline"]
    assert new.startswith(bench_all.INTRO)
    # Splicing is idempotent: the file reads back as it was written.
    assert bench_all.splice(new, {}) == new


def test_splice_drops_what_is_not_a_section_of_the_tool():
    text = bench_all.INTRO + "\nA note written by hand.\n\n" + _section("physics", "1", "day 1")
    spliced = bench_all.splice(text, {})
    assert "written by hand" not in spliced
    assert "| 1 |" in spliced


def test_only_runs_the_named_benchmark_and_splices_it_with_its_command_date_machine_and_load(tmp_path):
    output = tmp_path / "performance.md"
    kept = _section("physics", "kept", "2026-01-01 00:00 UTC")
    output.write_text(bench_all.splice("", {"physics": kept}), encoding="utf-8")
    assert bench_all.main(["--quick", "--only", "formation", "--output", str(output)]) == 0
    sections = bench_all.sections_of(output.read_text(encoding="utf-8"))
    assert list(sections) == ["physics", "formation"]
    assert sections["physics"] == kept
    head = sections["formation"].splitlines()[0]
    assert head.startswith("`python -m benchmarks.formation --repeats 1`: run ")
    assert "by `python -m benchmarks.all --quick --only formation --output " in head
    assert re.search(r"\d+ cores .*numpy [\d.]+.*; load average \(1, 5, 15 min\) [\d.]+ / [\d.]+ / [\d.]+ on \d+ "
                     r"cores at the start\.$", head)
    assert "### Formation law, one tick" in sections["formation"]


def test_every_suite_runs_its_benchmarks_own_options():
    # The command a section names is the one that measured it: its options parse as that benchmark's.
    for name, (full, quick) in bench_all.SUITES.items():
        module = importlib.import_module(f"benchmarks.{name}")
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)
        parser.parse_args(list(full))
        parser.parse_args(list(quick))
