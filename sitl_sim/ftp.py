"""MAVLink FTP answers of a vehicle without a file system.

Sessions close fine, everything else is "file not found", so MAVProxy and QGroundControl
fall back to the parameter protocol at once.
"""
from __future__ import annotations

from protocol.dialect import mavlink as M

FTP_PAYLOAD_LEN = 251


def ftp_reply(msg: M.MAVLink_message) -> M.MAVLink_message:
    """The FILE_TRANSFER_PROTOCOL answer to one request, addressed back to its sender."""
    request = bytes(msg.payload)
    seq = int.from_bytes(request[0:2], "little")
    session, opcode = request[2], request[3]
    closing = opcode in (M.MAV_FTP_OPCODE_TERMINATESESSION, M.MAV_FTP_OPCODE_RESETSESSION)
    reply_opcode = M.MAV_FTP_OPCODE_ACK if closing else M.MAV_FTP_OPCODE_NAK
    data = b"" if closing else bytes([M.MAV_FTP_ERR_FILENOTFOUND])
    header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, reply_opcode, len(data), opcode, 0, 0])
    payload = header + bytes(4) + data
    return M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                    list(payload.ljust(FTP_PAYLOAD_LEN, b"\x00")))
