"""Argument types shared by the ``gcs`` subcommands."""
from __future__ import annotations

import argparse
import math

from protocol.signing import SigningKeyError, parse_signing_key


def positive_float(text: str) -> float:
    """argparse type: a finite number greater than zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def signing_key(text: str) -> bytes:
    """argparse type: a MAVLink 2 signing key, see :func:`protocol.signing.parse_signing_key`."""
    try:
        return parse_signing_key(text)
    except SigningKeyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
