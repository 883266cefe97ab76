"""The .tlog recorder and reader, the link's packet tap, and the ground station's notes."""
from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.cli.main import main
from gcs.flight.flight_log import FlightLog, Note, parse_note
from protocol.dialect import mavlink as M
from protocol.link import open_link
from protocol.tlog import TIMESTAMP_BYTES, TlogDamaged, TlogError, TlogWriter, read_tlog

T0_S = 1_767_225_600.0  # 2026-01-01


def _frame(mav: M.MAVLink, msg: M.MAVLink_message) -> bytes:
    frame = msg.pack(mav)
    mav.seq = (mav.seq + 1) & 0xFF
    return frame


def _heartbeats(path: Path, count: int) -> list[int]:
    """Write ``count`` heartbeats 0.1 s apart; the byte offset of each record."""
    clock = iter(T0_S + 0.1 * k for k in range(count))
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    offsets, offset = [], 0
    with TlogWriter(path, clock=lambda: next(clock)) as tlog:
        for k in range(count):
            frame = _frame(mav, M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, k, 4, 3))
            offsets.append(offset)
            offset += TIMESTAMP_BYTES + len(frame)
            tlog.tap("rx" if k % 2 else "tx", frame)
        assert (tlog.rx_packets, tlog.tx_packets) == (count // 2, count - count // 2)
    return offsets


def test_pymavlink_reads_what_we_write(tmp_path):
    path = tmp_path / "hb.tlog"
    _heartbeats(path, 5)
    log = mavutil.mavlink_connection(str(path))
    seen = []
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        seen.append((msg.custom_mode, msg._timestamp))
    assert [mode for mode, _ in seen] == [0, 1, 2, 3, 4]
    assert [stamp for _, stamp in seen] == pytest.approx([T0_S + 0.1 * k for k in range(5)], abs=1e-6)


def test_read_tlog_gives_records_with_offsets_and_times(tmp_path):
    path = tmp_path / "hb.tlog"
    offsets = _heartbeats(path, 4)
    records = list(read_tlog(path))
    assert [r.offset for r in records] == offsets
    assert [r.message.custom_mode for r in records] == [0, 1, 2, 3]
    assert records[2].time_s == pytest.approx(T0_S + 0.2, abs=1e-6)


def test_a_truncated_log_stops_at_the_cut_record(tmp_path):
    path = tmp_path / "hb.tlog"
    offsets = _heartbeats(path, 4)
    path.write_bytes(path.read_bytes()[: offsets[3] + 12])
    reader = read_tlog(path)
    assert [r.message.custom_mode for r in (next(reader), next(reader), next(reader))] == [0, 1, 2]
    with pytest.raises(TlogDamaged) as info:
        next(reader)
    assert info.value.offset == offsets[3]
    assert f"truncated record at byte offset {offsets[3]}" in str(info.value)


@pytest.mark.parametrize(("where", "reason"), [(TIMESTAMP_BYTES + 12, "bad frame"), (0, "implausible timestamp"),
                                               (TIMESTAMP_BYTES, "no MAVLink frame start")])
def test_a_corrupt_record_stops_the_reading_where_it_is(tmp_path, where, reason):
    path = tmp_path / "hb.tlog"
    offsets = _heartbeats(path, 3)
    data = bytearray(path.read_bytes())
    data[offsets[1] + where] ^= 0xFF
    path.write_bytes(bytes(data))
    records = []
    with pytest.raises(TlogDamaged) as info:
        for record in read_tlog(path):
            records.append(record)
    assert len(records) == 1
    assert info.value.offset == offsets[1] and reason in info.value.reason


def test_frames_of_unknown_messages_are_skipped(tmp_path):
    path = tmp_path / "unknown.tlog"
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    unknown = bytearray(_frame(mav, M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)))
    unknown[7:10] = (60000).to_bytes(3, "little")  # a message id no dialect has
    with TlogWriter(path, clock=lambda: T0_S) as tlog:
        tlog.write(bytes(unknown))
        tlog.write(_frame(mav, M.MAVLink_heartbeat_message(2, 12, 0, 7, 4, 3)))
    assert [r.message.custom_mode for r in read_tlog(path)] == [7]


def test_missing_file_and_uncreatable_file_raise_tlog_error(tmp_path):
    with pytest.raises(TlogError, match="cannot read"):
        list(read_tlog(tmp_path / "nope.tlog"))
    with pytest.raises(TlogError, match="cannot create"):
        TlogWriter(tmp_path / "no-such-dir" / "x.tlog")


def test_a_full_disk_stops_recording_without_raising():
    tlog = TlogWriter(Path("/dev/full"))
    frame = bytes(200)
    for _ in range(10_000):  # 2 MB: more than the buffer, so the writes reach the disk
        tlog.write(frame)
    tlog.close()
    assert tlog.error is not None and "No space left" in tlog.error
    assert tlog.write(frame) is False


def test_link_tap_sees_every_frame_sent_and_received_once():
    async def body() -> tuple[list[tuple[str, bytes]], list[bytes]]:
        tapped: list[tuple[str, bytes]] = []
        server = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
        port = server.local_address[1]
        client = await open_link(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                 packet_tap=lambda direction, frame: tapped.append((direction, bytes(frame))))
        sent = []
        reply = client.wait_for(lambda m: m.get_type() == "HEARTBEAT", 2.0)
        request = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
        got = server.wait_for(lambda m: m.get_type() == "HEARTBEAT", 2.0)
        client.send(request)
        sent.append(bytes((await got).get_msgbuf()))
        server.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 4, 3))
        sent.append(bytes((await reply).get_msgbuf()))
        await client.aclose()
        await server.aclose()
        return tapped, sent

    tapped, frames = asyncio.run(body())
    assert tapped == [("tx", frames[0]), ("rx", frames[1])]


def test_notes_round_trip_through_a_log(tmp_path):
    path = tmp_path / "notes.tlog"
    log = FlightLog(path, system_id=42)
    system_ids = list(range(1, 31))  # more than one STATUSTEXT holds
    log.note_scenario("paper-three-continuous")
    log.note_start(rate_hz=20.0, system_ids=system_ids, leader_system_id=3)
    log.note_tick(0, time_s=12.345)
    log.note_end(completed=True)
    log.note_end(completed=False)
    log.close()
    records = list(read_tlog(path))
    assert {r.message.get_srcSystem() for r in records} == {42}
    notes = [parse_note(r.message) for r in records]
    assert notes[0] == Note("scenario", text="paper-three-continuous")
    orders = [n for n in notes if n is not None and n.kind == "order"]
    assert len(orders) > 1 and sum((n.system_ids for n in orders), ()) == tuple(system_ids)
    assert notes[len(orders) + 1] == Note("start", rate_hz=20.0, system_ids=(3,))
    tick = records[len(orders) + 2].message
    assert notes[len(orders) + 2] == Note("tick", tick=0) and tick.time_boot_ms == 12345
    assert [n.kind for n in notes[-2:]] == ["done", "stopped"]


def test_other_messages_are_not_notes():
    text = M.MAVLink_statustext_message(M.MAV_SEVERITY_INFO, b"Armed")
    other = M.MAVLink_named_value_int_message(0, b"rpm", 3)
    assert parse_note(text) is None and parse_note(other) is None


def test_replay_of_a_missing_file_is_one_line_and_exit_2(capsys):
    assert main(["replay", "/nonexistent/run.tlog"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["gcs replay: error: cannot read /nonexistent/run.tlog: No such file or directory"]


def test_replay_of_a_file_that_is_not_a_tlog_is_one_line_and_exit_2(tmp_path, capsys):
    junk = tmp_path / "junk.tlog"
    junk.write_text("this is not a telemetry log at all\n")
    assert main(["replay", str(junk), "--no-dashboard"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a .tlog" in err[0] and "byte offset 0" in err[0]


def test_replay_of_a_log_without_notes_asks_for_a_scenario(tmp_path, capsys):
    path = tmp_path / "foreign.tlog"
    _heartbeats(path, 3)
    assert main(["replay", str(path), "--no-dashboard"]) == 2
    assert "names no scenario" in capsys.readouterr().err
    assert main(["replay", str(path), "--no-dashboard", "--scenario", "paper-case1"]) == 2
    assert "no formation tick recorded" in capsys.readouterr().err
