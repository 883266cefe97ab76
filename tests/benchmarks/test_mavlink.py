"""The MAVLink benchmark's batch table: one row per message and tick size, both paths timed on the same bytes."""
from __future__ import annotations

import pytest

from benchmarks import mavlink
from protocol import batch_codec


def test_the_batch_table_has_every_message_at_every_size_with_ratios_of_its_own_figures():
    table = mavlink.measure_batch(number=40, sizes=[3, 8])
    assert [(row[0], row[1]) for row in table.rows] == [(cls.msgname, str(n)) for cls in batch_codec.BATCH_MESSAGES
                                                         for n in (3, 8)]
    for row in table.rows:
        cells = dict(zip(table.columns, row))
        for path in ("pack", "parse"):
            old = float(cells[f"pymavlink {path}"].removesuffix(" µs"))
            new = float(cells[f"batch {path}"].removesuffix(" µs"))
            assert old > 0 and new > 0
            assert float(cells[f"{path} ratio"].removesuffix("×")) == pytest.approx(old / new, rel=0.06, abs=0.06)
    assert any(note.startswith("signing senders (LOCAL_POSITION_NED, N = 3)") for note in table.notes)


def test_the_batch_timing_refuses_to_compare_paths_that_give_different_bytes(monkeypatch):
    real = batch_codec.pack_frames

    def off_by_one(msg_class, senders, rows):
        return [frame[:-1] + bytes([frame[-1] ^ 1]) for frame in real(msg_class, senders, rows)]

    monkeypatch.setattr(batch_codec, "pack_frames", off_by_one)
    with pytest.raises(RuntimeError, match="differ from pymavlink's"):
        mavlink.batch_us(batch_codec.BATCH_MESSAGES[0], 4, 8)
