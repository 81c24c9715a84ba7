"""MetaDrive's contact between the ego and a vehicle (`DrivingConfig.vehicle_contact`, on under task="metadrive"):
a replayed car that drives into a stopped ego shoves it along; a car the ego drives into stops it. Measured in
MetaDrive 0.4.3 (docs/metadrive_ego.md): a braking ego rear-ended by a logged car is pushed to the car's speed."""

from __future__ import annotations

import numpy as np
import pytest

from srpl_sumo.env.config import task_config
from srpl_sumo.env.driving_env import ScenarioDrivingEnv
from srpl_sumo.sim.geometry import box_corners, push_out

from .helpers import LANE1_Y, road_scenario, track

STEPS = 60
BRAKE = np.array([0.0, -1.0], np.float32)  # MetaDrive's action: [steering, throttle_brake]


def test_push_out_gives_the_shallowest_axis_pointing_to_the_box():
    box = box_corners(np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([4.0]), np.array([2.0]))[0]
    behind = box_corners(np.array([-3.5]), np.array([0.2]), np.array([0.0]), np.array([4.0]), np.array([2.0]))
    normal, depth = push_out(box, behind)
    np.testing.assert_allclose(normal[0], [1.0, 0.0], atol=1e-12)  # 0.5 m along x beats 1.8 m along y
    assert depth[0] == pytest.approx(0.5)
    beside = box_corners(np.array([0.3]), np.array([-1.7]), np.array([0.0]), np.array([4.0]), np.array([2.0]))
    normal, depth = push_out(box, beside)
    np.testing.assert_allclose(normal[0], [0.0, 1.0], atol=1e-12)
    assert depth[0] == pytest.approx(0.3)


def _episode(tmp_path, contact: bool, tracks) -> list[dict]:
    env = ScenarioDrivingEnv(scenario_objects=[road_scenario(tracks)], traffic="replay", cache_root=tmp_path,
                             config=task_config("metadrive", vehicle_contact=contact))
    env.reset(seed=0)
    rows = []
    for _ in range(STEPS - 5):
        _, _, term, trunc, info = env.step(BRAKE)
        rows.append({"x": env.ego.state.x, "speed": env.ego.state.speed_mps, "crash": info["crash_vehicle"]})
        if term or trunc:
            break
    env.close()
    return rows


def test_a_car_from_behind_shoves_a_braking_ego_along(tmp_path):
    """The ego brakes to a stop at x ~ 21; a logged car at 10 m/s comes up behind it from x = -20."""
    tracks = [track("ego", np.linspace(20.0, 80.0, STEPS), LANE1_Y, 2.0),
              track("behind", np.linspace(-20.0, -20.0 + 10.0 * 0.1 * (STEPS - 1), STEPS), LANE1_Y, 10.0)]
    free = _episode(tmp_path, False, tracks)
    pushed = _episode(tmp_path, True, tracks)
    assert any(r["crash"] for r in free) and any(r["crash"] for r in pushed)  # the crash is counted either way
    assert max(r["x"] for r in free) < 23.0  # without contact the car passes through the stopped ego
    assert max(r["x"] for r in pushed) > max(r["x"] for r in free) + 5.0
    assert max(r["speed"] for r in pushed) > 5.0  # near the car's 10 m/s, whatever the brake says


def test_a_parked_car_stops_the_ego(tmp_path):
    """The ego drives at its logged 10 m/s into a parked car 20 m ahead; full throttle."""
    tracks = [track("ego", np.linspace(10.0, 69.0, STEPS), LANE1_Y, 10.0),
              track("parked", np.full(STEPS, 32.0), LANE1_Y, 0.0)]
    ends = {}
    for contact in (False, True):
        env = ScenarioDrivingEnv(scenario_objects=[road_scenario(tracks)], traffic="replay", cache_root=tmp_path,
                                 config=task_config("metadrive", vehicle_contact=contact))
        env.reset(seed=0)
        for _ in range(30):
            env.step(np.array([0.0, 1.0], np.float32))
        ends[contact] = env.ego.state.x
        env.close()
    assert ends[False] > 36.0  # drove through the parked car
    assert ends[True] < 32.0 - 2.25 - 1.0  # held behind its rear bumper (ego half length 2.26 m)
