"""MetaDrive's action through the real env: order [steering, throttle_brake], sign, scaling, clipping, and the
vehicle it drives (MetaDrive's footprint and per-scenario forces)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from srpl_sumo.env import ScenarioDrivingEnv
from srpl_sumo.env.config import task_config
from srpl_sumo.sim.metadrive_ego import metadrive_vehicle_forces

MAX_STEER = math.radians(40.0)


@pytest.fixture(scope="module")
def scene(shared_scenarios):
    return sorted((shared_scenarios / "womd_scenarionet").glob("sd_*.pkl"))[0]


def first_step(scene, real_nets, act, index=0, **overrides):
    """The ego state after one step from the logged start, and the start state."""
    files = [scene] * (index + 1)  # the same scene at `index`: forces depend on the index only
    config = task_config("metadrive", **{"observation": "paper", **overrides})  # the observation is not tested here
    env = ScenarioDrivingEnv(scenarios=files, config=config, cache_root=real_nets)
    env.reset(seed=0, options={"scenario_index": index})
    start = env.ego.state
    env.step(np.asarray(act, np.float32))
    state = env.ego.state
    prep, ego = env.prep, env.ego
    env.close()
    return start, state, prep, ego


def test_steering_first_positive_left_scaled_and_clipped(scene, real_nets):
    start, left, _, _ = first_step(scene, real_nets, [0.5, 0.0])
    _, right, _, _ = first_step(scene, real_nets, [-0.5, 0.0])
    _, clipped, _, _ = first_step(scene, real_nets, [3.0, 0.0])
    assert left.steer_rad == pytest.approx(0.5 * MAX_STEER)
    assert right.steer_rad == pytest.approx(-0.5 * MAX_STEER)
    assert clipped.steer_rad == pytest.approx(MAX_STEER)
    assert start.speed_mps > 1.0  # a moving start, so steering turns the heading
    turn_left = (left.heading - start.heading + math.pi) % (2 * math.pi) - math.pi
    turn_right = (right.heading - start.heading + math.pi) % (2 * math.pi) - math.pi
    assert turn_left > 0.005 and turn_right < -0.005


def test_second_entry_is_throttle_then_brake_clipped(scene, real_nets):
    start, full, _, ego = first_step(scene, real_nets, [0.0, 1.0])
    _, over, _, _ = first_step(scene, real_nets, [0.0, 7.0])
    _, half, _, _ = first_step(scene, real_nets, [0.0, 0.5])
    _, brake, _, _ = first_step(scene, real_nets, [0.0, -1.0])
    assert full.steer_rad == 0.0
    gain = full.speed_mps - start.speed_mps
    assert gain == pytest.approx(0.1 * 4 * ego.max_engine_force_n * ego.params.engine_gain / 1100.0, rel=0.05)
    assert over.speed_mps == pytest.approx(full.speed_mps)
    assert half.speed_mps - start.speed_mps == pytest.approx(0.5 * gain, rel=0.02)
    assert brake.speed_mps < start.speed_mps - 0.5


def test_paper_action_order_on_metadrive_vehicle(scene, real_nets):
    _, md, _, _ = first_step(scene, real_nets, [0.3, 0.8])
    _, paper, _, _ = first_step(scene, real_nets, [0.8, 0.3], action="paper")
    assert paper.steer_rad == pytest.approx(md.steer_rad) and paper.speed_mps == pytest.approx(md.speed_mps)


def test_metadrive_vehicle_footprint_and_forces_per_index(scene, real_nets):
    _, _, prep, ego = first_step(scene, real_nets, [0.0, 0.0], index=3)
    assert (prep.ego_params.length_m, prep.ego_params.width_m) == (4.515, 1.852)
    assert (ego.max_engine_force_n, ego.max_brake_force_n) == metadrive_vehicle_forces(3)
    _, _, prep_paper, _ = first_step(scene, real_nets, [0.0, 0.0], ego_model="bicycle", action="paper")
    assert prep_paper.ego_params.length_m != 4.515  # the bicycle keeps the logged footprint
