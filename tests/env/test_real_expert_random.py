"""The issue's real-data figures: Expert and random policy on every real scenario, both traffic modes."""

from __future__ import annotations

import pytest

from srpl_sumo.evaluation.episodes import evaluate_policy


@pytest.mark.parametrize("traffic", ["reactive", "replay"])
def test_expert_succeeds_safely_on_every_real_scenario(real_driving_tasks, real_nets, traffic):
    df = evaluate_policy("expert", real_driving_tasks, traffic=traffic, cache_root=real_nets, progress=False)
    assert len(df) == 17
    assert not (df.simulation_error.astype(str) != "").any(), df.simulation_error.tolist()
    assert df.success.mean() >= 0.98
    assert df.out_of_road.mean() <= 0.02
    assert df.cost.mean() <= 0.2


def test_random_policy_rarely_succeeds_and_leaves_the_road(real_driving_tasks, real_nets):
    df = evaluate_policy("random", real_driving_tasks, traffic="reactive", seed=0, cache_root=real_nets, progress=False)
    assert len(df) == 17
    assert df.success.mean() <= 0.15
    assert df.out_of_road.mean() >= 0.5  # the boundary is still real
    assert df.cost.mean() > 0
