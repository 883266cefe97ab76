"""The argparse types both command lines share: what each accepts, and one-line refusals."""
from __future__ import annotations

import argparse

import pytest

from protocol.cli_types import count, non_negative, port, positive_float, positive_int, probability, system_id


@pytest.mark.parametrize("parse, text, value", [
    (positive_float, "2.5", 2.5), (positive_int, "3", 3), (count, "0", 0), (non_negative("seconds"), "0", 0.0),
    (probability, "20%", 0.2), (probability, "0.5", 0.5), (port, "65535", 65535), (system_id, "255", 255),
])
def test_accepts(parse, text, value):
    assert parse(text) == pytest.approx(value)


@pytest.mark.parametrize("parse, text", [
    (positive_float, "0"), (positive_float, "nan"), (positive_float, "x"), (positive_int, "0"), (positive_int, "1.5"),
    (count, "-1"), (non_negative("seconds"), "-0.1"), (non_negative("seconds"), "inf"), (probability, "1.5"),
    (probability, "x%"), (port, "0"), (port, "70000"), (system_id, "256"), (system_id, "one"),
])
def test_refuses_in_one_line(parse, text):
    with pytest.raises(argparse.ArgumentTypeError) as info:
        parse(text)
    assert "\n" not in str(info.value) and repr(text) in str(info.value) or text in str(info.value)
