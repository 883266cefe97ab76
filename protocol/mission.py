"""The MAVLink mission protocol's facts as each autopilot family implements them.

The vehicle side (:mod:`sitl_sim.mission_server`) runs one state machine for both
families; what differs is held in a :class:`MissionFacts`: capacities, the frames and
commands taken per mission type, timings, and which MAV_MISSION_RESULT answers which
mistake. :data:`protocol.px4.PX4_MISSION` and :data:`protocol.ardupilot.ARDUCOPTER_MISSION`
are the two, read from PX4's ``mavlink_mission.cpp`` and ArduPilot's
``MissionItemProtocol*.cpp`` and checked against the real firmware
(``../shared/peers``, December 2026).

Frames: a MISSION_ITEM_INT carries latitude and longitude as degrees x 1e7 in ``x`` and
``y``; the legacy MISSION_ITEM carries degrees as floats. The ``*_INT`` frame numbers say
the same thing as their float twins (:data:`INT_FRAME_OF`).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from protocol.dialect import mavlink as M

MISSION = M.MAV_MISSION_TYPE_MISSION
FENCE = M.MAV_MISSION_TYPE_FENCE
RALLY = M.MAV_MISSION_TYPE_RALLY
ALL_TYPES = M.MAV_MISSION_TYPE_ALL
MISSION_TYPES = (MISSION, FENCE, RALLY)

INT_FRAME_OF: Mapping[int, int] = {
    M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
"""Float frame -> its ``_INT`` twin."""
FLOAT_FRAME_OF: Mapping[int, int] = {int_frame: frame for frame, int_frame in INT_FRAME_OF.items()}
"""``_INT`` frame -> its float twin."""
GLOBAL_FRAMES = frozenset(INT_FRAME_OF) | frozenset(FLOAT_FRAME_OF)
"""Frames whose x, y are latitude and longitude."""

FENCE_COMMANDS = frozenset({
    M.MAV_CMD_NAV_FENCE_RETURN_POINT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION})
POLYGON_VERTEX_COMMANDS = frozenset({M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                     M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
RALLY_COMMANDS = frozenset({M.MAV_CMD_NAV_RALLY_POINT})


def int_frame(frame: int) -> int:
    """``frame`` in the ``_INT`` numbering (frames without a twin unchanged)."""
    return INT_FRAME_OF.get(frame, frame)


def float_frame(frame: int) -> int:
    """``frame`` in the float numbering (frames without a twin unchanged)."""
    return FLOAT_FRAME_OF.get(frame, frame)


@dataclass(frozen=True, kw_only=True)
class MissionFacts:
    """How one family answers the mission protocol.

    Attributes:
        max_items: mission type -> how many items it stores (a larger MISSION_COUNT gets
            MAV_MISSION_NO_SPACE).
        frames: the frames an item may have (others: MAV_MISSION_UNSUPPORTED_FRAME).
        commands: mission type -> the MAV_CMDs an item of that type may carry (others:
            MAV_MISSION_UNSUPPORTED).
        refused_in_mission: commands refused in a MISSION-type upload with MAV_MISSION_ERROR
            (PX4 refuses fence and rally items there).
        upload_timeout_s: an upload with nothing received for this long is given up.
        rerequest_interval_s: the vehicle re-requests the item it waits for this often.
        timeout_result: the MISSION_ACK sent when an upload times out (None: none is sent).
        timeout_text: the STATUSTEXT said then, with ``timeout_severity``.
        capacity_text: a MISSION_COUNT beyond the capacity is also answered with the STATUSTEXT
            "Only N items are supported" (ArduPilot).
        busy_result: the answer to a MISSION_COUNT (or a download) from a second partner while a
            transfer is open.
        wrong_item_result: the answer to an item other than the one requested (None: ignored).
        bad_request_result: the answer to a MISSION_REQUEST(_INT) of an item it has not got.
        bad_request_ends_download: whether that answer also ends the download (PX4).
        count_before_bad_request: send MISSION_COUNT before that answer, to tell the ground
            station the real size (ArduPilot).
        clear_all_types_result: the answer to MISSION_CLEAR_ALL of MAV_MISSION_TYPE_ALL.
        home_is_item_zero: mission item 0 is home: always readable, and read back as home
            whatever was uploaded there (ArduPilot).
        atomic_upload: the new items replace the old only when the upload completes (PX4,
            which writes to the other dataman slot); else each item is written as it comes
            and the old mission is truncated at MISSION_COUNT (ArduPilot).
        requests_legacy: uploads request items with the legacy MISSION_REQUEST whatever the
            ground station sends (ArduPilot); else with MISSION_REQUEST_INT unless the ground
            station spoke the legacy messages last (PX4's ``_int_mode``).
        download_int_frames: a downloaded MISSION_ITEM_INT carries ``_INT`` frame numbers (PX4);
            else the float numbers in either message (ArduPilot).
        legacy_warning: STATUSTEXTs said once when the ground station uses MISSION_REQUEST and
            MISSION_ITEM (ArduPilot); None: nothing said.
        complete_text: STATUSTEXT said when a mission (not fence or rally) upload completes.
        mission_current_interval_s: MISSION_CURRENT is sent this often unasked (PX4's mission
            manager, 1 Hz); None: only when it changes (ArduPilot streams it in a group).
        fence_vertex_check_at_end: polygon vertex counts are checked when the fence upload
            completes, giving MAV_MISSION_ERROR if a polygon is incomplete (ArduPilot); else
            each vertex item with a count below 3 is refused as it comes (PX4).
        stateful_download: a download is a transfer with a partner and an expected next
            request, refused out of order and timed out (PX4); else each request is answered
            on its own (ArduPilot).
        count_restarts_upload: a MISSION_COUNT from the uploading partner starts the upload
            again (ArduPilot); else it is a re-request of item 0 if none has come, and refused
            as busy after (PX4).
        unknown_type_result: the answer to a mission type the family lacks.
        current_mission_mode: MISSION_CURRENT.mission_mode while not flying a mission.
        guided_item_goto: a MISSION_ITEM(_INT) of the mission type with ``current`` 2, outside an upload,
            is a GUIDED go-to, answered with MISSION_ACK ACCEPTED or ERROR (ArduPilot's
            GCS_MAVLINK::handle_mission_item, as MAVProxy's ``guided`` sends it); else it is an item
            without a transfer (PX4).
    """

    max_items: Mapping[int, int]
    frames: frozenset[int]
    commands: Mapping[int, frozenset[int]]
    refused_in_mission: frozenset[int]
    upload_timeout_s: float
    rerequest_interval_s: float
    timeout_result: int | None
    timeout_text: str
    timeout_severity: int
    capacity_text: bool
    busy_result: int
    wrong_item_result: int | None
    bad_request_result: int
    bad_request_ends_download: bool
    count_before_bad_request: bool
    clear_all_types_result: int
    home_is_item_zero: bool
    atomic_upload: bool
    requests_legacy: bool
    download_int_frames: bool
    legacy_warning: tuple[str, str] | None
    complete_text: str | None
    mission_current_interval_s: float | None
    fence_vertex_check_at_end: bool
    stateful_download: bool
    count_restarts_upload: bool
    unknown_type_result: int
    current_mission_mode: int
    guided_item_goto: bool = False
