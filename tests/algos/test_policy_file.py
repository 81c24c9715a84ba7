"""Published policy files: the round trip gives the same actions, and an env of another observation layout
refuses them in one line (issue 29 item 3)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from srpl_sumo.algos.core.networks import GaussianActor
from srpl_sumo.algos.core.normalize import RunningNormalizer
from srpl_sumo.algos.policy import POLICY_FORMAT, Policy, load_policy, save_policy
from srpl_sumo.env.config import task_config

PAPER = task_config("paper")
"""The layout a policy of this branch's env is trained on (read from the config, not assumed)."""


def _policy(srpl: bool, obs_dim: int, layout: str, task: str = "paper") -> Policy:
    torch.manual_seed(3)
    normalizer = RunningNormalizer(obs_dim)
    normalizer.update(np.random.default_rng(0).normal(0.5, 0.2, (64, obs_dim)).astype(np.float32))
    augmenter, extra = None, 0
    cfg = {"algo": "ppo_lag", "srpl": srpl, "seed": 0, "hidden_sizes": [32, 16], "activation": "tanh", "s2c": None}
    if srpl:
        from srpl_sumo.srpl import S2CConfig, SRPLAugmenter

        s2c = S2CConfig(hidden=(16, 16))
        augmenter = SRPLAugmenter(obs_dim, s2c, seed=0)
        augmenter.attach_normalizer(normalizer)
        extra = augmenter.extra_dim
        cfg["s2c"] = {"hidden": [16, 16]}
    actor = GaussianActor(obs_dim + extra, 2, (32, 16), "tanh")
    return Policy(actor, normalizer, augmenter, np.array([-1, -1]), np.array([1, 1]), cfg, task=task,
                  observation_layout=layout, env={"task": task, "rules": "metadrive", "traffic": "replay"})


@pytest.mark.parametrize("srpl", [False, True])
def test_policy_file_round_trip_gives_the_same_actions(tmp_path, srpl):
    policy = _policy(srpl, PAPER.obs_dim, PAPER.observation_layout)
    policy.train_scenario_set_hash = "ab" * 32
    path = save_policy(policy, tmp_path / "p.pt", env_steps=1234)
    state = torch.load(path, weights_only=True)
    assert state["format"] == POLICY_FORMAT and state["env_steps"] == 1234
    assert (state["augmenter"] is not None) == srpl and "buffer" not in (state["augmenter"] or {})
    back = load_policy(path)
    obs = np.random.default_rng(1).uniform(0, 1, (50, PAPER.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(back.act(obs), policy.act(obs))
    assert back.observation_layout == PAPER.observation_layout and back.task == "paper"
    assert back.env == {"task": "paper", "rules": "metadrive", "traffic": "replay"}
    assert back.label == ("S-PPOLag" if srpl else "PPOLag") and back.train_scenario_set_hash == "ab" * 32
    assert path.stat().st_size < 4 * 2**20


def test_checkpoint_export_keeps_the_training_task(tmp_path):
    """A tiny real training run on the toy env has no layout; its export round-trips the actions."""
    from srpl_sumo.algos import TrainConfig, train
    from srpl_sumo.algos.policy import export_policy

    run = train(TrainConfig(algo="ppo_lag", env_id="srpl_sumo/ToyHazard-v0", total_steps=200, steps_per_epoch=100,
                            hidden_sizes=(16,), torch_threads=1), tmp_path / "run", progress=False)
    out = export_policy(run, tmp_path / "policies" / "ppo_lag.pt")
    a, b = load_policy(run), load_policy(out)
    obs = np.random.default_rng(2).normal(size=(20, a.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(a.act(obs), b.act(obs))
    assert b.observation_layout is None


def test_layout_mismatch_is_refused_in_one_line(shared_scenarios, tmp_path, capsys):
    from srpl_sumo.cli import main
    from srpl_sumo.evaluation import evaluate_policy

    scene = str(shared_scenarios / "womd_scenarionet")
    other = task_config("metadrive")  # its declared layout differs from paper's
    assert other.observation_layout != PAPER.observation_layout
    policy = _policy(False, PAPER.obs_dim, PAPER.observation_layout)
    with pytest.raises(ValueError, match="observation_layout"):
        evaluate_policy(policy, scene, traffic="replay", config=other, progress=False)
    path = save_policy(policy, tmp_path / "p.pt")
    code = main(["evaluate", "--policy", str(path), "--scenarios", scene, "--task", "metadrive",
                 "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "observation_layout" in err and "paper:" in err
    assert not (tmp_path / "x.csv").exists()


def test_evaluate_policy_file_needs_nothing_else(shared_scenarios, tmp_path):
    """`evaluate --policy FILE` takes task, rules and traffic from the file and gives the rows the policy object
    gives; a metadrive-task ablation that keeps the paper observation accepts the same file."""
    from srpl_sumo.cli import main
    from srpl_sumo.evaluation import evaluate_policy

    scene = str(shared_scenarios / "womd_scenarionet")
    policy = _policy(False, PAPER.obs_dim, PAPER.observation_layout)
    path = save_policy(policy, tmp_path / "p.pt")
    out = tmp_path / "cli.csv"
    assert main(["evaluate", "--policy", str(path), "--scenarios", scene, "--out", str(out)]) == 0
    cli = pd.read_csv(out)
    ref = evaluate_policy(policy, scene, traffic="replay", config=task_config("paper", rules="metadrive"),
                          progress=False)
    assert (cli.task == "paper").all() and (cli.rules == "metadrive").all() and (cli.traffic == "replay").all()
    cols = ["scenario_id", "reward", "cost", "route_completion", "success", "length"]
    pd.testing.assert_frame_equal(cli[cols], ref[cols], check_dtype=False)
    ablation = task_config("metadrive", observation="paper", action="paper", ego_model="bicycle")
    df = evaluate_policy(load_policy(path), scene, traffic="replay", config=ablation, episodes=1, progress=False)
    assert (df.task == "metadrive").all()


def test_driving_checkpoint_loads_where_libsumo_is_absent(tmp_path):
    """MetaDrive's venv has no libsumo: a driving run's checkpoint must still load there (its layout check is left
    to the input-size check); with libsumo the layout is read from the task as before."""
    import subprocess
    import sys

    from srpl_sumo.algos import TrainConfig, train
    from srpl_sumo.algos.config import DRIVING_ENV_ID

    run = train(TrainConfig(algo="ppo_lag", env_id="srpl_sumo/ToyHazard-v0", total_steps=200, steps_per_epoch=100,
                            hidden_sizes=(16,), torch_threads=1), tmp_path / "run", progress=False)
    ckpt = run / "checkpoints" / "last.pt"
    state = torch.load(ckpt, weights_only=True)  # made to look like a metadrive-task driving run's checkpoint
    state["config"] = {**state["config"], "env_id": DRIVING_ENV_ID, "env_kwargs": {"task": "metadrive"}}
    torch.save(state, ckpt)
    assert load_policy(ckpt).observation_layout == task_config("metadrive").observation_layout
    code = ("import sys; sys.modules['libsumo'] = None\n"
            "from srpl_sumo.algos.policy import load_policy\n"
            f"p = load_policy({str(ckpt)!r}); print(p.task, p.observation_layout)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["metadrive", "None"]
