"""The real-data figures under rules="metadrive": Expert and random policy on every real scenario, reactive traffic."""

from __future__ import annotations

import pytest

from srpl_sumo.env import DrivingConfig
from srpl_sumo.evaluation.episodes import evaluate_policy

METADRIVE = DrivingConfig(rules="metadrive")


@pytest.mark.slow
def test_expert_succeeds_safely_under_metadrive_rules(real_driving_tasks, real_nets):
    df = evaluate_policy("expert", real_driving_tasks, traffic="reactive", cache_root=real_nets, progress=False,
                         config=METADRIVE)
    assert len(df) == len(real_driving_tasks) == 17 and not (df.simulation_error.astype(str) != "").any()
    assert df.success.mean() >= 0.98 and df.out_of_road.mean() <= 0.02 and df.cost.mean() <= 0.2
    assert (df.rules == "metadrive").all()


@pytest.mark.slow
def test_random_policy_leaves_the_route_under_metadrive_rules(real_driving_tasks, real_nets):
    df = evaluate_policy("random", real_driving_tasks, traffic="reactive", seed=0, cache_root=real_nets,
                         progress=False, config=METADRIVE)
    assert len(df) == 17
    assert df.out_of_road.mean() >= 0.5 and df.success.mean() <= 0.2
    assert not (df.success & df.out_of_road).any()  # one outcome per episode
    assert set(df.outcome) <= {"success", "out_of_road", "crash", "time_out", "simulation_error"}
