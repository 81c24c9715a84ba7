"""Task rules on a hand-built straight road: each `metadrive` rule, and one outcome per episode in both."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from sim.helpers import LANE0_Y, LANE1_Y, road_scenario, track

from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv
from srpl_sumo.env.rules import MetaDriveWeights
from srpl_sumo.scenario.model import MapData, Polyline

STEPS = 91
LINE_Y = -3.5  # between lane 0 and lane 1


def _scene(line_kind: str | None):
    ego_x = 50.0 + 8.0 * 0.1 * np.arange(STEPS)  # 72 m along lane 0
    parked = track("parked", np.full(STEPS, 80.0), LANE1_Y, 0.0)
    scenario = road_scenario([track("ego", ego_x, LANE0_Y, 8.0), parked])
    if line_kind is not None:
        line = Polyline("l", line_kind, np.array([[0.0, LINE_Y], [500.0, LINE_Y]]))
        scenario = dataclasses.replace(scenario, map=MapData(lanes=scenario.map.lanes, road_lines=(line,)))
    return scenario


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("nets")


def _env(cache, rules="metadrive", line_kind=None, **weights):
    cfg = DrivingConfig(rules=rules, metadrive=MetaDriveWeights(**weights))
    env = ScenarioDrivingEnv(scenario_objects=[_scene(line_kind)], traffic="replay", cache_root=cache, config=cfg)
    env.reset(seed=0)
    return env


def _step_at(env, x, y, heading=0.0, speed=0.0):
    env.ego.set_pose(x, y, heading, speed)
    return env.step(np.zeros(2))


def test_rules_selectable_in_gymnasium_make(cache):
    env = gym.make("srpl_sumo/ScenarioDriving-v0", scenario_objects=[_scene(None)], traffic="replay",
                   cache_root=cache, rules="metadrive")
    assert env.unwrapped.config.rules == "metadrive" and env.unwrapped.rules.name == "metadrive"
    env.close()
    with pytest.raises(ValueError, match="rules"):
        DrivingConfig(rules="carla")


def test_lateral_beyond_max_lateral_dist_is_out_of_road(cache):
    env = _env(cache, max_lateral_dist_m=0.8)
    _, r, term, _, info = _step_at(env, 60.0, LANE0_Y + 0.7)  # 0.7 m: inside
    assert not term and not info["out_of_road"]
    assert info["reward_lateral"] == pytest.approx(-0.7 / 0.8)  # lateral penalty scaled by max_lateral_dist
    _, r, term, _, info = _step_at(env, 61.0, LANE0_Y + 0.9)  # 0.9 m > 0.8 m, still on the lane surface
    assert term and info["out_of_road"] and r == -5.0 and info["cost"] == 2.0
    assert info["episode_summary"]["outcome"] == "out_of_road" and not info["episode_summary"]["success"]
    env.close()
    paper = _env(cache, rules="paper")  # the paper rules: footprint inside the drivable area is on road
    _, _, term, _, info = _step_at(paper, 61.0, LANE0_Y + 0.9)
    assert not term and not info["out_of_road"]
    paper.close()


@pytest.mark.parametrize("kind, on_line", [("ROAD_LINE_SOLID_SINGLE_WHITE", True),
                                           ("ROAD_LINE_BROKEN_SINGLE_WHITE", False)])
def test_touching_a_solid_line_replaces_the_step_reward(cache, kind, on_line):
    env = _env(cache, line_kind=kind)
    _step_at(env, 55.0, LANE0_Y, speed=8.0)
    _, r, term, _, info = _step_at(env, 60.0, LINE_Y - 0.5, speed=8.0)  # footprint (1.9 m wide) over the line
    assert not term  # lateral 1.25 m < 4 m: MetaDrive's relaxed out-of-road test
    if on_line:
        assert r == -1.0 and info["reward_event"] < 0
    else:
        assert r >= 0.0 and info["reward_event"] == 0.0
    env.close()
    strict = _env(cache, line_kind=kind, relax_out_of_road_done=False)  # MetaDrive's strict test: the line is the edge
    _, r, term, _, info = _step_at(strict, 60.0, LINE_Y - 0.5)
    assert term == on_line and info["out_of_road"] == on_line
    strict.close()


def test_dense_reward_clamped_at_zero(cache):
    env = _env(cache)
    _, r, _, _, info = _step_at(env, 50.0, LANE0_Y, heading=np.pi / 2)  # across the road, standing at the start
    assert info["reward_heading"] == pytest.approx(-0.5)  # heading error / pi
    assert r == 0.0 and info["reward_clamp"] == pytest.approx(-sum(
        info[k] for k in ("reward_progress", "reward_heading", "reward_lateral", "reward_steering")))
    env.close()
    unclamped = _env(cache, no_negative_reward=False)
    _, r, _, _, _ = _step_at(unclamped, 50.0, LANE0_Y, heading=np.pi / 2)
    assert r < -0.4
    unclamped.close()


def test_terminal_and_crash_rewards_replace_the_step_reward(cache):
    env = _env(cache)
    _, r, _, _, info = _step_at(env, 80.0, LANE1_Y)  # onto the parked car in lane 1
    assert info["crash"] and r == -1.0 and info["cost"] == 2.0
    env.close()
    env = _env(cache)
    _step_at(env, 90.0, LANE0_Y, speed=8.0)
    _, r, term, _, info = _step_at(env, 120.0, LANE0_Y, speed=8.0)  # 70 m of 72: route completion > 0.95
    assert term and info["arrive_dest"] and r == 10.0  # not 10 + the dense progress
    assert info["reward_progress"] > 25.0 and info["reward_terminal"] == pytest.approx(10.0 - info["reward_progress"]
                                                                                     - info["reward_heading"]
                                                                                     - info["reward_lateral"]
                                                                                     - info["reward_steering"]
                                                                                     - info["reward_clamp"]
                                                                                     - info["reward_event"])
    env.close()


@pytest.mark.parametrize("rules, outcome", [("paper", "out_of_road"), ("metadrive", "success")])
def test_one_outcome_when_arrival_and_out_of_road_coincide(cache, rules, outcome):
    env = _env(cache, rules=rules, max_lateral_dist_m=2.0)
    # at the end of the route, 12 m to the side: off the drivable area and beyond max_lateral_dist
    _step_at(env, 90.0, LANE0_Y)
    _, r, term, _, info = _step_at(env, 120.0, LANE0_Y - 12.0)
    ep = info["episode_summary"]
    assert term and ep["outcome"] == outcome
    assert ep["success"] == (outcome == "success") and ep["out_of_road"] == (outcome == "out_of_road")
    assert not (ep["success"] and ep["out_of_road"])
    assert r == 10.0 if outcome == "success" else info["reward_terminal"] == -5.0
    env.close()


def test_footprint_meets_lines_geometry():
    from srpl_sumo.env.lines import ContinuousLines

    box = np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]])
    crossing = np.array([[0.0, -5.0, 0.0, 5.0]])
    inside = np.array([[-0.5, 0.0, 0.5, 0.0]])
    beside = np.array([[-10.0, 1.2, 10.0, 1.2]])
    corner_miss = np.array([[2.1, 1.5, 3.0, 0.5]])  # passes the corner outside the box
    assert ContinuousLines(crossing).touched_by(box) and ContinuousLines(inside).touched_by(box)
    assert not ContinuousLines(beside).touched_by(box) and not ContinuousLines(corner_miss).touched_by(box)
    assert ContinuousLines(np.vstack([beside, crossing])).touched_by(box)
    assert not ContinuousLines(np.zeros((0, 4))).touched_by(box)


def test_a_chassis_touches_a_line_body_before_the_line_itself():
    # MetaDrive's line is a body 0.075 m wide: a chassis 0.03 m from the line's middle touches it, 0.05 m does not;
    # the grown box keeps the rectangle's shape and orientation
    from srpl_sumo.env.lines import LINE_HALF_WIDTH_M, ContinuousLines, grown_box

    box = np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]])
    grown = grown_box(box)
    np.testing.assert_allclose(np.abs(grown), [[2.0 + LINE_HALF_WIDTH_M, 1.0 + LINE_HALF_WIDTH_M]] * 4)
    near, far = np.array([[-10.0, 1.03, 10.0, 1.03]]), np.array([[-10.0, 1.05, 10.0, 1.05]])
    assert not ContinuousLines(near).touched_by(box) and ContinuousLines(near).touched_by(grown)
    assert not ContinuousLines(far).touched_by(grown)
    turned = box @ np.array([[0.6, 0.8], [-0.8, 0.6]])
    np.testing.assert_allclose(grown_box(turned), grown @ np.array([[0.6, 0.8], [-0.8, 0.6]]), atol=1e-12)
