"""Reloading the scenario in memory restores SUMO's post-load state: episodes identical to a full load."""

from __future__ import annotations

import numpy as np
import pytest

from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv
from srpl_sumo.sim import SumoOptions


def _episode(env: ScenarioDrivingEnv, index: int, actions: np.ndarray) -> tuple[np.ndarray, list[dict]]:
    obs, _ = env.reset(seed=11, options={"scenario_index": index})
    frames, infos = [obs], []
    for a in actions:
        obs, _, term, trunc, info = env.step(a)
        frames.append(obs)
        infos.append({k: v for k, v in info.items() if k != "episode_summary"})
        if term or trunc:
            break
    return np.stack(frames), infos


@pytest.mark.parametrize("set_name", ["womd_scenarionet", "nuscenes_scenarionet", "womd_gpudrive"])
def test_warm_reset_replays_a_full_load_bit_for_bit(shared_scenarios, tmp_path, set_name):
    # a gentle action sequence keeps the ego on the road long enough for traffic to react to it; a random
    # one ends episodes at other steps, so the cleared simulations differ from one episode to the next
    gentle = np.stack([np.full(90, 0.3), 0.05 * np.sin(np.arange(90) / 9.0)], -1).astype(np.float32)
    rough = np.random.default_rng(0).uniform(-1, 1, (90, 2)).astype(np.float32)
    plan = [(0, gentle), (0, rough), (0, gentle), (1, gentle), (1, rough), (1, gentle), (0, gentle)]

    def env(warm: bool) -> ScenarioDrivingEnv:
        return ScenarioDrivingEnv(scenarios=str(shared_scenarios / set_name), traffic="reactive",
                                  cache_root=str(tmp_path), config=DrivingConfig(sumo=SumoOptions(warm_reset=warm)))

    cold_env = env(False)
    try:
        cold = [_episode(cold_env, i, actions) for i, actions in plan]
        assert cold_env.session.warm_loads == 0
    finally:
        cold_env.close()
    warm_env = env(True)
    try:
        warm = [_episode(warm_env, i, actions) for i, actions in plan]
        assert warm_env.session.warm_loads == 4  # the scenario in memory was cleared, not loaded again
    finally:
        warm_env.close()
    for k, ((c_obs, c_info), (w_obs, w_info)) in enumerate(zip(cold, warm)):
        np.testing.assert_array_equal(c_obs, w_obs, err_msg=f"episode {k}")
        assert c_info == w_info, f"episode {k}"
    assert len(cold[0][0]) > 20  # the comparison covered a real stretch of driving
