"""MetaDrive's spawn rule (`DrivingConfig.spawn_filter`): a logged vehicle is not put in the scene while its
centre lies within 8 m ahead or behind and 2 m beside the ego's, tried again every step."""

from __future__ import annotations

import numpy as np

from srpl_sumo.env.config import DrivingConfig
from srpl_sumo.env.driving_env import ScenarioDrivingEnv
from srpl_sumo.scenario.model import ObjectType
from srpl_sumo.sim.traffic import BackgroundTraffic, LoggedObjects

from .helpers import LANE0_Y, LANE1_Y, road_scenario, track

STEPS = 40


def _scene():
    x = np.full(STEPS, 50.0)
    late = np.arange(STEPS) >= 5  # appears at step 5
    return road_scenario([
        track("ego", np.linspace(10.0, 49.0, STEPS), LANE0_Y, 10.0),
        track("ahead", x - 40 + 5.0, LANE0_Y, 0.0, valid=late),        # 15 m: 5 m ahead of the ego at step 5
        track("walker", x - 40 + 5.0, LANE0_Y + 1.0, 0.0, ObjectType.PEDESTRIAN, valid=late),
        track("beside", x - 40 + 5.0, LANE0_Y + 2.5, 0.0, valid=late),  # 2.5 m beside: outside the zone
        track("early", x - 25.0, LANE0_Y, 0.0),                       # 25 m, present from step 0
    ])


def _present(traffic: BackgroundTraffic, step: int) -> set[str]:
    rows = traffic.replay_rows[traffic._shown[traffic.replay_rows]]
    return {traffic.objects.ids[r] for r in rows if traffic.objects.valid[r, step]}


def test_vehicles_on_the_ego_wait_others_enter_present_ones_stay():
    sc = _scene()
    objects = LoggedObjects(sc)
    traffic = BackgroundTraffic(objects, [], "replay", spawn_filter=True)
    ego = sc.ego
    seen = {}
    for step in range(STEPS):
        traffic.admit(step, float(ego.x[step]), float(ego.y[step]), 0.0)
        seen[step] = _present(traffic, step)
        assert len(traffic.frame(step).kind) == len(seen[step])
    assert seen[0] == {"early"}
    assert seen[5] == {"early", "walker", "beside"}  # "ahead" is 5 m in front of the ego: held back
    first = min(s for s in seen if "ahead" in seen[s])
    assert abs(ego.x[first] - 15.0) >= 8.0 and abs(ego.x[first - 1] - 15.0) < 8.0  # retried each step
    assert all("early" in seen[s] for s in range(STEPS))  # reached by the ego later, but already present
    traffic.admit(STEPS, 0.0, 0.0, 0.0)
    assert len(traffic.frame(STEPS).kind) == 0  # all traffic gone when the log ends


def test_without_the_filter_every_valid_object_is_in_the_scene():
    sc = _scene()
    traffic = BackgroundTraffic(LoggedObjects(sc), [], "replay")
    traffic.admit(5, float(sc.ego.x[5]), LANE0_Y, 0.0)
    assert len(traffic.frame(5).kind) == 4


def test_a_car_logged_on_the_ego_start_is_no_crash_with_the_filter(tmp_path):
    """A policy ego (not replayed) starting on a parked car: a crash at step 1 without the rule, none with it."""
    sc = road_scenario([track("ego", np.linspace(10.0, 49.0, STEPS), LANE1_Y, 10.0),
                        track("parked", np.full(STEPS, 13.0), LANE1_Y, 0.0)])
    crashes = {}
    for flag in (False, True):
        env = ScenarioDrivingEnv(scenario_objects=[sc], traffic="replay", config=DrivingConfig(spawn_filter=flag),
                                 cache_root=tmp_path)
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.zeros(2))
        crashes[flag] = info["crash"]
        env.close()
    assert crashes == {False: True, True: False}
