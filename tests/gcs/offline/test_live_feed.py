import numpy as np

from gcs.offline.live_feed import OfflineFeed, is_live
from gcs.scenarios.scenario import load_scenario


def test_the_offline_feed_flies_the_scenario_script_through_the_filter_and_its_silence():
    scenario = load_scenario("live-target-silent")
    assert is_live(scenario) and not is_live(load_scenario("paper-three-continuous"))
    feed = OfflineFeed(scenario)
    for k in range(0, 50 * 20 + 1):
        around = feed.surroundings(k / 20, np.zeros(3))
    np.testing.assert_allclose(around.target_pos_m, scenario.target.position_m(50.0), atol=0.01)  # degE7, not better
    for k in range(50 * 20 + 1, 120 * 20 + 1):
        around = feed.surroundings(k / 20, np.array([1.0, 2.0, 10.0]))
    assert feed.world.target_lost and around.target_pos_m.tolist() == [1.0, 2.0, 10.0]
    assert feed.world.summary(120.0)["target"]["lost"] == [[102.85, None]]  # last report 99.8 s, + 3 s
