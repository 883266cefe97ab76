"""gcs.flight.setpoint_track: the leader's setpoints and positions read back from a flight's .tlog."""
from __future__ import annotations

import numpy as np
import pytest

from gcs.flight.flight_log import FlightLog
from gcs.flight.setpoint_track import TrackError, leader_track
from gcs.flight.setpoints import POSITION_ONLY_TYPE_MASK, SETPOINT_TYPE_MASK
from protocol.dialect import mavlink

LEADER, MEMBER = 2, 3


def _frame(msg, system_id: int) -> bytes:
    return msg.pack(mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1))


def _position(x_m: float, system_id: int = LEADER) -> bytes:
    return _frame(mavlink.MAVLink_local_position_ned_message(0, x_m, 0.0, -10.0, 0.0, 0.0, 0.0), system_id)


def _setpoint(x_m: float, target: int = LEADER, mask: int = POSITION_ONLY_TYPE_MASK) -> bytes:
    return _frame(mavlink.MAVLink_set_position_target_local_ned_message(
        0, target, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, x_m, 0.0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0), 255)


def test_each_setpoint_is_paired_with_the_report_of_the_next_tick(tmp_path):
    log = FlightLog(tmp_path / "run.tlog")
    log.tlog.write(_setpoint(99.0, mask=SETPOINT_TYPE_MASK))  # the climb, before the formation: not counted
    log.note_start(rate_hz=20.0, system_ids=[LEADER, MEMBER], leader_system_id=LEADER)
    for k in range(4):
        log.tlog.write(_position(0.1 * k - 0.05))  # the leader's report that opens tick k
        log.tlog.write(_position(50.0, MEMBER))
        log.note_tick(k, time_s=0.05 * k)
        if k < 3:  # the last tick samples only
            log.tlog.write(_setpoint(50.0, target=MEMBER))
            log.tlog.write(_setpoint(0.1 * (k + 1)))
    log.note_end(completed=True)
    log.tlog.write(_setpoint(7.0, mask=SETPOINT_TYPE_MASK))  # the hold while landing: not counted
    log.close()
    track = leader_track(tmp_path / "run.tlog")
    assert track.tick_s == 0.05
    np.testing.assert_allclose(track.setpoints_m[:, 0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(track.positions_m[:, 0], [0.05, 0.15, 0.25])  # each 0.05 m behind
    assert track.type_masks == (POSITION_ONLY_TYPE_MASK,) * 3


def test_a_log_without_a_formation_or_unreadable_is_a_track_error(tmp_path):
    log = FlightLog(tmp_path / "empty.tlog")
    log.tlog.write(_position(1.0))
    log.close()
    with pytest.raises(TrackError, match="no formation"):
        leader_track(tmp_path / "empty.tlog")
    with pytest.raises(TrackError, match="missing.tlog"):
        leader_track(tmp_path / "missing.tlog")
