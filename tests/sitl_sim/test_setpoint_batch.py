"""A batch of SET_POSITION_TARGET_LOCAL_NED converted at once gives the targets the decoded way gives, one by one."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.dialect import mavlink as M
from protocol.frames import used_fields
from sitl_sim.autopilot import Target
from sitl_sim.setpoint_batch import FastTarget, SetpointFields, read_setpoints
from sitl_sim.setpoints import local_target

HOMES = np.array([[0.0, 0.0, 0.0], [5.0, -3.0, 1.5], [99_990.0, 0.0, 0.0]])
# Every frame reaches vehicle target_system - 1 (1..3); vehicle 2 takes no LOCAL_NED; target 0 goes the decoded way.
ROUTES = np.full((1, 256), -1, np.int64)
ROUTES[0, 1:4] = [0, 1, 2]
TAKES_LOCAL_NED = np.array([True, False, True])

# Mostly values well inside the limits (50 m/s, 50 m/s², 100 km, 4π rad, 20 rad/s), so that a setpoint is often
# taken; some at a limit, either side; a few anything at all (NaN, inf).
_small = st.floats(-19.0, 19.0, width=32)
_value = st.one_of(_small, _small, _small, _small, _small, _small,
                   st.sampled_from([50.0, 50.1, -50.1, 1e5 - 10.0, 1e5 + 20, 20.0, -20.1]), st.floats(width=32))
_setpoint = st.builds(
    lambda target, frame, mask, values: M.MAVLink_set_position_target_local_ned_message(7, target, 1, frame, mask,
                                                                                         *values),
    st.integers(0, 4), st.sampled_from([M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_LOCAL_OFFSET_NED]),
    st.one_of(st.integers(0, 0xFFFF), st.sampled_from([0, 0b0000_1111_1111_1000, 0b0000_1100_0011_1111,
                                                       0b0000_0101_1111_1111, 0b0000_1111_1111_1111])),
    st.lists(_value, min_size=11, max_size=11))


def _same(a: Target, b: Target) -> bool:
    return all((x is None and y is None) or (x is not None and y is not None and np.array_equal(x, y))
               for x, y in zip((a.pos_m, a.vel_mps, a.acc_mps2, a.yaw_rad, a.yaw_rate_radps),
                               (b.pos_m, b.vel_mps, b.acc_mps2, b.yaw_rad, b.yaw_rate_radps)))


@settings(max_examples=300, deadline=None)
@given(st.lists(_setpoint, min_size=1, max_size=12))
def test_a_batch_converts_as_the_decoded_way(messages):
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = [msg.pack(gcs) for msg in messages]
    items = read_setpoints(frames, lambda k: None, route_tables=ROUTES, route_of=np.zeros(len(frames), np.int64),
                           home_enu_m=HOMES, takes_local_ned=TAKES_LOCAL_NED)
    assert len(items) == len(frames)
    for msg, item in zip(messages, items):
        index = msg.target_system - 1
        reaches = msg.target_system in (1, 2, 3) and TAKES_LOCAL_NED[index]
        decoded = M.MAVLink(None).decode(bytearray(msg.pack(M.MAVLink(None, srcSystem=255, srcComponent=190))))
        if not reaches or msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            assert isinstance(item, SetpointFields)  # the decoded way
            assert item == tuple(getattr(decoded, name) for name in SetpointFields._fields) or any(
                isinstance(v, float) and math.isnan(v) for v in item)
            continue
        expected = local_target(decoded, used_fields(decoded.type_mask), HOMES[index], lambda: None)
        if expected.problem() is not None:
            assert isinstance(item, SetpointFields)  # refused: the decoded way says why
        else:
            assert isinstance(item, FastTarget) and item.index == index and _same(item.target, expected)
