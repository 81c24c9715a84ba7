"""An ego whose drive is off the mapped roads (a car-park aisle 20 m beside the only road) is screened out
as an off-map ego, in one line; an ego on the road is kept."""

from __future__ import annotations

import numpy as np

from srpl_sumo.net.screening import screen_kind, screen_scenario
from sim.helpers import LANE0_Y, road_scenario, track

STEPS = 91


def test_off_map_ego_is_screened_with_its_cause(tmp_path):
    x = 50.0 + 4.0 * 0.1 * np.arange(STEPS)
    scenario = road_scenario([track("ego", x, LANE0_Y - 20.0, 4.0), track("car", x + 20.0, LANE0_Y, 4.0)])
    reason = screen_scenario(scenario, tmp_path)
    assert reason is not None and "off-map ego" in reason and "tracks[ego]" in reason and "\n" not in reason
    assert screen_kind(reason) == "off-map ego"


def test_ego_on_the_road_is_kept(tmp_path):
    x = 50.0 + 4.0 * 0.1 * np.arange(STEPS)
    assert screen_scenario(road_scenario([track("ego", x, LANE0_Y, 4.0)]), tmp_path) is None
