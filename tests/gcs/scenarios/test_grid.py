"""Generated grid scenarios: N vehicles, the leader in the middle."""
from __future__ import annotations

import numpy as np

from gcs.scenarios.grid import grid_scenario


def test_grid_scenario_lays_out_count_vehicles_with_the_leader_in_the_middle():
    scenario = grid_scenario(count=10, spacing_m=25.0)
    assert scenario.vehicle_count == 10
    pos = scenario.initial_positions_m
    assert np.allclose(pos[:, 2], 0.0)
    assert np.allclose(pos[1] - pos[0], [25.0, 0.0, 0.0])
    assert scenario.leader == 5  # (25, 25): nearest the centre (33.75, 22.5) of a 4-column grid
    assert scenario.planar and scenario.field.far_field == "continuous"
