"""The issue's real-data figures: Expert and random policy on every real scenario, both traffic modes."""

from __future__ import annotations

import pytest

from srpl_sumo.evaluation.episodes import evaluate_policy
from srpl_sumo.net.screening import screen_scenarios
from srpl_sumo.scenario import find_scenario_files


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("nets")


@pytest.fixture(scope="module")
def real_files(shared_scenarios, cache):
    """The driving tasks among the 18 real scenarios: scene-0553's logged ego never moves (screened out)."""
    files = find_scenario_files([shared_scenarios])
    assert len(files) == 18
    kept, screened = screen_scenarios(files, cache_root=cache)
    assert [row["kind"] for row in screened] == ["parked ego"] and "scene-0553" in screened[0]["reason"]
    return kept


@pytest.mark.parametrize("traffic", ["reactive", "replay"])
def test_expert_succeeds_safely_on_every_real_scenario(real_files, cache, traffic):
    df = evaluate_policy("expert", real_files, traffic=traffic, cache_root=cache, progress=False)
    assert len(df) == 17
    assert not (df.simulation_error.astype(str) != "").any(), df.simulation_error.tolist()
    assert df.success.mean() >= 0.98
    assert df.out_of_road.mean() <= 0.02
    assert df.cost.mean() <= 0.2


def test_random_policy_rarely_succeeds_and_leaves_the_road(real_files, cache):
    df = evaluate_policy("random", real_files, traffic="reactive", seed=0, cache_root=cache, progress=False)
    assert len(df) == 17
    assert df.success.mean() <= 0.15
    assert df.out_of_road.mean() >= 0.5  # the boundary is still real
    assert df.cost.mean() > 0
