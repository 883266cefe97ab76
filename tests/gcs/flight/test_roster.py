"""gcs.flight.roster: which autopilot heard flies as which vehicle, and who may not share an id."""
from __future__ import annotations

import pytest

from gcs.flight.roster import HeardAutopilot, Roster, format_vehicle_id, parse_vehicle_ids
from gcs.flight.vehicle import DuplicateSystemId
from protocol.dialect import mavlink as M


def _heard(sysid: int, *, network: str = "", link: int = 0, component: int = 1,
           origin: str = "127.0.0.1:14540") -> HeardAutopilot:
    msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_STANDBY, 3)
    msg._header = M.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=component)
    return HeardAutopilot(network=network, link_index=link, url=f"udpin:0.0.0.0:{14550 + link}", origin=origin,
                          heartbeat=msg)


def _roster(*heard: HeardAutopilot) -> Roster:
    roster = Roster(gcs_system_id=255)
    for one in heard:
        roster.hear(one)
    return roster


def test_vehicles_fly_in_ascending_system_id_across_links_once_enough_are_heard():
    roster = _roster(_heard(7, link=1), _heard(3))
    assert roster.pooled(3, networks=[""]) is None
    roster.hear(_heard(5, link=1))
    roster.hear(_heard(9))
    assert [a.system_id for a in roster.pooled(3, networks=[""])] == [3, 5, 7]  # 9 is left alone


def test_named_vehicles_fly_in_the_order_named_and_the_rest_fill_in_ascending():
    roster = _roster(_heard(1), _heard(2), _heard(3), _heard(4))
    assert [a.system_id for a in roster.pooled(2, networks=[""], wanted=[("", 4), ("", 2)])] == [4, 2]
    assert [a.system_id for a in roster.pooled(3, networks=[""], wanted=[("", 3), None, None])] == [3, 1, 2]
    assert roster.pooled(1, networks=[""], wanted=[("", 8)]) is None


def test_networks_keep_their_own_system_ids_and_order():
    roster = _roster(_heard(2, network="south", link=1), _heard(1, network="south", link=1),
                     _heard(2, network="north"), _heard(1, network="north"))
    chosen = roster.pooled(4, networks=["north", "south"])
    assert [format_vehicle_id(a.key) for a in chosen] == ["north:1", "north:2", "south:1", "south:2"]


def test_one_link_per_vehicle_takes_the_first_autopilot_of_each_link():
    roster = _roster(_heard(4, link=1), _heard(8), _heard(2))
    assert [a.system_id for a in roster.per_link([None, None])] == [8, 4]
    assert [a.system_id for a in roster.per_link([2, None])] == [2, 4]
    assert roster.per_link([None, None, None]) is None


@pytest.mark.parametrize("second, message", [
    (_heard(3, link=1), r"^system id 3 answers on both udpin:0\.0\.0\.0:14550 and udpin:0\.0\.0\.0:14551 "
                        r"\(component 1 from 127\.0\.0\.1:14540, component 1 from 127\.0\.0\.1:14540\)"),
    (_heard(3, component=2), r"^system id 3 answers twice on udpin:0\.0\.0\.0:14550: component 1 from "
                             r"127\.0\.0\.1:14540 and component 2 from 127\.0\.0\.1:14540; give every vehicle"),
    (_heard(3, origin="127.0.0.1:14541"), r"answers twice on .*component 1 from 127\.0\.0\.1:14540 and component 1 "
                                          r"from 127\.0\.0\.1:14541"),
])
def test_two_autopilots_with_one_system_id_stop_the_start_naming_both(second, message):
    roster = _roster(_heard(3))
    with pytest.raises(DuplicateSystemId, match=message):
        roster.hear(second)
    assert roster.hear(_heard(3)) is False  # the same one again is no duplicate
    _roster(_heard(3, network="north"), _heard(3, network="south", link=1))  # two networks: two vehicles


def test_an_autopilot_with_the_ground_stations_id_is_refused():
    with pytest.raises(DuplicateSystemId, match="system id 255, the ground station's own"):
        _roster(_heard(255))


def test_vehicle_ids_parse_as_the_command_line_writes_them():
    assert parse_vehicle_ids("3, 1,north:2") == (("", 3), ("", 1), ("north", 2))
    for bad, why in (("0", "not a system id"), ("x", "not a system id"), ("1,1", "named twice"),
                     ("north:300", "not a system id")):
        with pytest.raises(ValueError, match=why):
            parse_vehicle_ids(bad)
