"""What the subcommands write the same way: exit codes, the one-line error, the metrics JSON."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def error(prog: str, message: object, *, code: int = EXIT_USAGE) -> int:
    """Print ``PROG: error: MESSAGE`` as one line on stderr; returns ``code``."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def cannot_write(prog: str, exc: OSError, path: object, *, code: int = EXIT_USAGE) -> int:
    """:func:`error` for a file that could not be written (``path`` if the error names none)."""
    return error(prog, f"cannot write {exc.filename or path}: {exc.strerror or exc}", code=code)


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    """Write ``metrics`` as JSON; OSError on failure."""
    path.write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")
