"""`paper_clamped`: the study's reward with its dense part clamped at 0, the terminal term unclamped."""

from __future__ import annotations

import numpy as np
import pytest

from srpl_sumo.env.driving_env import DrivingConfig, ScenarioDrivingEnv
from srpl_sumo.scenario.synthetic import generate_set


@pytest.fixture(scope="module")
def scenario():
    return generate_set("womd-like", 1, 7)


def _episode(rules: str, scenario, tmp_path) -> list[dict]:
    env = ScenarioDrivingEnv(scenario_objects=scenario, config=DrivingConfig(rules=rules), cache_root=tmp_path,
                             traffic="replay")
    infos, rewards = [], []
    env.reset(seed=0)
    for _ in range(10_000):  # hard left: off the lane, negative dense reward, then off the road (or time out)
        _, r, term, trunc, info = env.step(np.array([0.5, 1.0], np.float32))
        infos.append(info)
        rewards.append(r)
        if term or trunc:
            break
    env.close()
    return list(zip(rewards, infos))


def test_dense_reward_is_clamped_and_the_terminal_term_is_not(scenario, tmp_path):
    paper, clamped = _episode("paper", scenario, tmp_path), _episode("paper_clamped", scenario, tmp_path)
    assert len(paper) == len(clamped)  # same drive: the rules change rewards, not dynamics
    dense = [i["reward_progress"] + i["reward_heading"] + i["reward_lateral"] for _, i in paper]
    assert min(dense) < 0, "the drive never earned a negative dense reward: the test shows nothing"
    for (r_p, i_p), (r_c, i_c) in zip(paper, clamped):
        d = i_p["reward_progress"] + i_p["reward_heading"] + i_p["reward_lateral"]
        assert r_c == pytest.approx(max(d, 0.0) + i_p["reward_terminal"])
        assert r_p == pytest.approx(d + i_p["reward_terminal"])
        assert i_c["cost"] == i_p["cost"]
    last = clamped[-1][1]
    assert last["episode_summary"]["outcome"] in ("out_of_road", "time_out")
    assert last["reward_terminal"] == -5.0 and clamped[-1][0] <= -5.0 + max(0.0, dense[-1]) + 1e-9  # -5 still falls
    assert last["episode_summary"]["sum_reward_clamp"] > 0
