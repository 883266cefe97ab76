"""Building the command lines loads no library: ``gcs --help`` and ``sitl-fleet --help`` stay quick."""
from __future__ import annotations

import json
import subprocess
import sys

# What the parsers must not load: the numerics, the MAVLink dialect, the event loop, the dashboard.
HEAVY = ("numpy", "numba", "scipy", "pymavlink", "asyncio", "rich", "matplotlib")


def test_parser_modules_import_nothing_heavy():
    code = ("import json, sys; import gcs.cli.main, sitl_sim.cli; "
            "gcs.cli.main.build_parser(); sitl_sim.cli.build_parser(); "
            f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert json.loads(result.stdout) == []


def test_help_prints_without_loading_a_library():
    for module in ("gcs", "sitl_sim"):
        result = subprocess.run([sys.executable, "-X", "importtime", "-m", module, "--help"], capture_output=True,
                                text=True, check=False, timeout=60)
        assert result.returncode == 0 and "usage:" in result.stdout
        loaded = {line.split("|")[-1].strip().split(".")[0] for line in result.stderr.splitlines()}
        assert not loaded & set(HEAVY), (module, sorted(loaded & set(HEAVY)))
