"""What the subcommands write the same way: exit codes, the one-line error, the metrics JSON."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_PROPERTY = 3  # the flight ran to its end, but its verdict failed (gcs.record.verdict)
EXIT_INTERRUPTED = 130
FLIGHT_EXIT_STATUS = (f"exit status: 0 the flight kept every property of its verdict; {EXIT_FAILED} it failed "
                      f"(a vehicle or a link, or a file not written); {EXIT_USAGE} bad usage or input; "
                      f"{EXIT_PROPERTY} it flew but broke a property (safety distance, obstacle clearance, flew to "
                      f"the end, none lost, none released, lag: metrics[\"verdict\"] says which); "
                      f"{EXIT_INTERRUPTED} interrupted")


def error(prog: str, message: object, *, code: int = EXIT_USAGE) -> int:
    """Print ``PROG: error: MESSAGE`` as one line on stderr; returns ``code``."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def cannot_write(prog: str, exc: OSError, path: object, *, code: int = EXIT_USAGE) -> int:
    """:func:`error` for a file that could not be written (``path`` if the error names none)."""
    return error(prog, f"cannot write {exc.filename or path}: {exc.strerror or exc}", code=code)


def verdict_status(prog: str, metrics: dict[str, Any]) -> int:
    """0 if the flight's verdict passed, else one line naming the broken properties and :data:`EXIT_PROPERTY`."""
    from gcs.record.verdict import describe_failures

    verdict = metrics["verdict"]
    if verdict["passed"]:
        return 0
    return error(prog, f"the flight broke {describe_failures(verdict)}", code=EXIT_PROPERTY)


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    """Write ``metrics`` as JSON; OSError on failure."""
    path.write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")
