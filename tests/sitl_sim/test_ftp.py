"""FTP answers of a vehicle without files: sessions close, everything else is "file not found"."""
from __future__ import annotations

from protocol.dialect import mavlink as M
from sitl_sim.ftp import ftp_reply


def _request(seq: int, opcode: int):
    payload = seq.to_bytes(2, "little") + bytes([7, opcode]) + bytes(247)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    return mav.decode(bytearray(M.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload)).pack(mav)))


def test_closing_a_session_is_acked_and_anything_else_is_file_not_found():
    ack = bytes(ftp_reply(_request(41, M.MAV_FTP_OPCODE_TERMINATESESSION)).payload)
    assert int.from_bytes(ack[0:2], "little") == 42 and ack[2] == 7 and ack[3] == M.MAV_FTP_OPCODE_ACK
    reply = ftp_reply(_request(0xFFFF, M.MAV_FTP_OPCODE_OPENFILERO))
    nak = bytes(reply.payload)
    assert int.from_bytes(nak[0:2], "little") == 0 and nak[3] == M.MAV_FTP_OPCODE_NAK
    assert nak[4] == 1 and nak[12] == M.MAV_FTP_ERR_FILENOTFOUND
    assert (reply.target_system, reply.target_component) == (255, 190)
