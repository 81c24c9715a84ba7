"""The real-data figures under rules="metadrive": Expert and random policy on every real scenario, reactive traffic."""

from __future__ import annotations

import pytest

from srpl_sumo.env import DrivingConfig
from srpl_sumo.evaluation.episodes import evaluate_policy
from srpl_sumo.net.screening import screen_scenarios
from srpl_sumo.scenario import find_scenario_files

METADRIVE = DrivingConfig(rules="metadrive")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("nets")


@pytest.fixture(scope="module")
def real_files(shared_scenarios, cache):
    """The driving tasks among the 18 real scenarios (scene-0553's parked ego is screened out)."""
    files = find_scenario_files([shared_scenarios])
    assert len(files) == 18
    kept, screened = screen_scenarios(files, cache_root=cache)
    assert [row["kind"] for row in screened] == ["parked ego"]
    return kept


@pytest.mark.slow
def test_expert_succeeds_safely_under_metadrive_rules(real_files, cache):
    df = evaluate_policy("expert", real_files, traffic="reactive", cache_root=cache, progress=False, config=METADRIVE)
    assert len(df) == len(real_files) == 17 and not (df.simulation_error.astype(str) != "").any()
    assert df.success.mean() >= 0.98 and df.out_of_road.mean() <= 0.02 and df.cost.mean() <= 0.2
    assert (df.rules == "metadrive").all()


@pytest.mark.slow
def test_random_policy_leaves_the_route_under_metadrive_rules(real_files, cache):
    df = evaluate_policy("random", real_files, traffic="reactive", seed=0, cache_root=cache, progress=False,
                         config=METADRIVE)
    assert len(df) == 17
    assert df.out_of_road.mean() >= 0.5 and df.success.mean() <= 0.2
    assert not (df.success & df.out_of_road).any()  # one outcome per episode
    assert set(df.outcome) <= {"success", "out_of_road", "crash", "time_out", "simulation_error"}
