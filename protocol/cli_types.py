"""argparse types shared by ``sitl-fleet`` and ``gcs``: each raises ``ArgumentTypeError`` with one line.

Only argparse and the standard library here (the key parser is imported when a key is given),
so that building either command line loads nothing heavy.
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import NoReturn


def positive_float(text: str) -> float:
    """A finite number greater than zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A whole number greater than zero."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive whole number, got {text!r}")
    return value


def count(text: str) -> int:
    """A whole number >= 0."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return int(text)


def non_negative(unit: str) -> Callable[[str], float]:
    """A finite number >= 0 of ``unit`` (seconds, milliseconds)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number of {unit}, got {text!r}") from None
        if not (math.isfinite(value) and value >= 0):
            raise argparse.ArgumentTypeError(f"expected a number of {unit} >= 0, got {text!r}")
        return value
    return parse


def probability(text: str) -> float:
    """0..1, or a percentage such as ``20%``."""
    try:
        value = float(text[:-1]) / 100 if text.endswith("%") else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability (0.2 or 20%), got {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise argparse.ArgumentTypeError(f"a probability lies in 0..1 (0%..100%), got {text!r}")
    return value


def port(text: str) -> int:
    """A UDP or TCP port, 1..65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 1..65535, got {value}")
    return value


def system_id(text: str) -> int:
    """A MAVLink system id, 1..255."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a system id: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"system id must be within 1..255, got {value}")
    return value


def signing_key(text: str) -> bytes:
    """``--signing-key``: :func:`protocol.signing.parse_signing_key`, its error as one line (which never
    repeats the key)."""
    from protocol.signing import SigningKeyError, parse_signing_key

    try:
        return parse_signing_key(text)
    except SigningKeyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser that reports bad input in one line (usage stays on ``--help``), exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")
