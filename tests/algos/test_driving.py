"""Each algorithm trains two (tiny) epochs on real WOMD scenarios through libsumo, and the policy exports."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from srpl_sumo.algos import ALGORITHMS, load_policy, train
from srpl_sumo.algos.config import DRIVING_COST_LIMIT, DRIVING_ENV_ID, TrainConfig
from srpl_sumo.algos.core.trainer import deterministic_progress


@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("sumo_nets")


def _config(algo: str, scenarios, cache_root, **kw) -> TrainConfig:
    return TrainConfig(algo=algo, env_id=DRIVING_ENV_ID, total_steps=256, steps_per_epoch=128, seed=0,
                       cost_limit=DRIVING_COST_LIMIT,
                       env_kwargs={"scenarios": [str(scenarios / "womd_scenarionet")], "traffic": "reactive",
                                   "cache_root": str(cache_root)}, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_two_epochs_on_real_scenarios(algo, shared_scenarios, cache_root, tmp_path):
    run = train(_config(algo, shared_scenarios, cache_root), tmp_path / algo, progress=False)
    with open(run / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [128, 256]
    assert all(np.isfinite(float(r["losses/critic_r"])) for r in rows)
    policy = load_policy(run)
    act = policy.act(np.full((4, 156), 0.5, np.float32))
    assert act.shape == (4, 2) and np.all(np.isfinite(act))


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_srpl_agent_on_real_scenarios(algo, shared_scenarios, cache_root, tmp_path):
    from srpl_sumo.srpl import S2CConfig

    s2c = S2CConfig(updates_per_epoch=5, min_buffer_size=16, batch_size=32)
    run = train(_config(algo, shared_scenarios, cache_root, srpl=True, s2c=s2c), tmp_path / algo, progress=False)
    with open(run / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [128, 256]
    policy = load_policy(run / "final.pt")
    assert policy.actor.mean[0].in_features == 156 + s2c.n_bins
    assert policy.act(np.full((2, 156), 0.5, np.float32)).shape == (2, 2)


@pytest.mark.slow
def test_two_workers_on_real_scenarios_match_their_own_rerun(shared_scenarios, cache_root, tmp_path):
    """Each worker process runs its own SUMO and collects its segment alone; the run is reproducible."""
    runs = [train(_config("ppo_lag", shared_scenarios, cache_root, num_workers=2), tmp_path / name, progress=False)
            for name in ("a", "b")]
    texts = [deterministic_progress(run) for run in runs]
    assert texts[0] == texts[1]
    with open(runs[0] / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [128, 256]
    assert float(rows[0]["charts/episodes"]) >= 1
