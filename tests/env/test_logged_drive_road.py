"""Where the task's own logged driver drove is road for the out-of-road test (`logged_drive_is_road`), and
only there: the Expert's drive over ground the map leaves out is no longer judged off road, a policy ego
elsewhere off the map still is, and the observation (side detector) does not see the logged drive."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv
from sim.helpers import LANE0_Y, road_scenario, track

STEPS = 91


@pytest.fixture(scope="module")
def verge(tmp_path_factory):
    """The logged ego drives lane 0 but pulls 2.7 m out to the right for steps 30-60: its box then
    reaches ~1 m beyond the lane surface, onto ground that no lane, kerb or other drive maps (a verge)."""
    x = 50.0 + 8.0 * 0.1 * np.arange(STEPS)
    offset = np.where((np.arange(STEPS) >= 30) & (np.arange(STEPS) <= 60), -2.7, 0.0)
    y = LANE0_Y + np.convolve(np.pad(offset, 5, mode="edge"), np.ones(11) / 11, mode="valid")
    ego = dataclasses.replace(track("ego", x, LANE0_Y, 8.0), y=y)
    return road_scenario([ego]), tmp_path_factory.mktemp("nets")


def _expert(verge, **cfg) -> dict:
    scenario, cache = verge
    env = ScenarioDrivingEnv(scenario_objects=[scenario], traffic="replay", cache_root=cache,
                             config=DrivingConfig(rules="paper", ego_control="log_replay", **cfg))
    try:
        env.reset(seed=0)
        while True:
            _, _, term, trunc, info = env.step(np.zeros(2))
            if term or trunc:
                return info["episode_summary"]
    finally:
        env.close()


def test_expert_over_unmapped_verge_is_judged_off_road_without_the_rule(verge):
    assert _expert(verge, logged_drive_is_road=False)["outcome"] == "out_of_road"


def test_expert_over_unmapped_verge_succeeds_with_the_rule(verge):
    summary = _expert(verge)
    assert summary["outcome"] == "success" and summary["cost"] == 0.0


def test_policy_off_the_logged_drive_is_still_out_of_road(verge):
    scenario, cache = verge
    env = ScenarioDrivingEnv(scenario_objects=[scenario], traffic="replay", cache_root=cache,
                             config=DrivingConfig(rules="paper"))
    try:
        env.reset(seed=0)
        env.ego.set_pose(60.0, LANE0_Y - 4.0, 0.0, 8.0)  # beyond the lane, where the log never drove
        _, _, term, _, info = env.step(np.zeros(2))
        assert info["out_of_road"] and term
    finally:
        env.close()


def test_observation_does_not_see_the_logged_drive(verge):
    """The side detector reads the map's drivable area, with and without the rule: the same observation."""
    scenario, cache = verge
    obs = []
    for flag in (True, False):
        env = ScenarioDrivingEnv(scenario_objects=[scenario], traffic="replay", cache_root=cache,
                                 config=DrivingConfig(rules="paper", ego_control="log_replay", logged_drive_is_road=flag))
        try:
            o, _ = env.reset(seed=0)
            seq = [o]
            for _ in range(40):
                o, *_ = env.step(np.zeros(2))
                seq.append(o)
            obs.append(np.stack(seq))
        finally:
            env.close()
    np.testing.assert_array_equal(obs[0], obs[1])
