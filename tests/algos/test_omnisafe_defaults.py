"""The learners' defaults are OmniSafe 0.5.0's, checked against values read from the wheel and by hand."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import torch

from srpl_sumo.algos import ALGORITHMS, CONSTRAINED, TOY_ENV_ID, TrainConfig, train
from srpl_sumo.algos.core import RunningNormalizer, fisher_vector_product
from srpl_sumo.algos.core.learner import linear_decay_lr
from srpl_sumo.algos.core.trainer import make_learner, planned_epochs

# values of omnisafe-0.5.0/omnisafe/configs/on-policy/<Algo>.yaml that this project's configs carry
# (the study overrides hidden sizes, total steps and the cost limit)
OMNISAFE_YAML = {
    "ppo_lag": {"update_iters": 40, "minibatch_size": 64, "target_kl": 0.02, "entropy_coef": 0.0, "clip_ratio": 0.2,
                "actor_lr": 3e-4, "critic_lr": 3e-4, "linear_lr_decay": True, "lambda_init": 0.001,
                "lambda_lr": 0.035},
    "p3o": {"update_iters": 10, "minibatch_size": 64, "target_kl": 0.02, "entropy_coef": 0.0, "clip_ratio": 0.2,
            "actor_lr": 3e-4, "critic_lr": 3e-4, "linear_lr_decay": True, "kappa": 20.0},
    "ppo": {"update_iters": 40, "minibatch_size": 64, "target_kl": 0.02, "actor_lr": 3e-4, "critic_lr": 3e-4,
            "linear_lr_decay": True},
    "cpo": {"update_iters": 10, "minibatch_size": 128, "target_kl": 0.01, "cg_damping": 0.1, "cg_iters": 15,
            "fvp_sample_freq": 1, "actor_lr": None, "critic_lr": 1e-3, "line_search_steps": 20,
            "line_search_decay": 0.8},
    "trpo_pid": {"update_iters": 10, "minibatch_size": 128, "target_kl": 0.01, "cg_damping": 0.1, "cg_iters": 15,
                 "fvp_sample_freq": 1, "actor_lr": None, "critic_lr": 1e-3, "line_search_steps": 15,
                 "kp": 0.1, "ki": 0.01, "kd": 0.01, "d_delay": 10, "alpha_p": 0.95, "alpha_d": 0.95,
                 "i_init": 0.001},
    "crpo": {"update_iters": 10, "minibatch_size": 128, "target_kl": 0.01, "cg_damping": 0.1, "cg_iters": 15,
             "fvp_sample_freq": 1, "actor_lr": None, "critic_lr": 1e-3, "distance": 2.0},
}
TRAIN_YAML = {"gamma": 0.99, "gae_lambda": 0.95, "gae_lambda_c": 0.95, "critic_norm_coef": 0.001,
              "max_grad_norm": 40.0, "obs_normalize": True, "jc_window": 50, "steps_per_epoch": 20_000}


@pytest.mark.parametrize("algo", sorted(OMNISAFE_YAML))
def test_algorithm_defaults_are_the_wheels(algo):
    cfg = ALGORITHMS[algo].config()
    for key, value in OMNISAFE_YAML[algo].items():
        assert getattr(cfg, key) == value, f"{algo}.{key}"


def test_train_defaults_are_the_wheels_with_the_studys_settings():
    cfg = TrainConfig()
    for key, value in TRAIN_YAML.items():
        assert getattr(cfg, key) == value, key
    assert cfg.hidden_sizes == (512, 256, 128) and cfg.total_steps == 3_840_000
    assert [ALGORITHMS[a].label for a in CONSTRAINED] == ["CPO", "PPOLag", "TRPOPID", "OnCRPO", "P3O"]


def test_linear_lr_after_k_of_n_epochs():
    # LinearLR(start 1, end 0, total_iters=n) after k steps: lr0 * (1 - k / n)
    assert linear_decay_lr(3e-4, 0, 4) == 3e-4
    assert linear_decay_lr(3e-4, 1, 4) == pytest.approx(2.25e-4, rel=1e-12)
    assert linear_decay_lr(3e-4, 3, 4) == pytest.approx(0.75e-4, rel=1e-12)
    assert linear_decay_lr(3e-4, 4, 4) == 0.0 and linear_decay_lr(3e-4, 5, 4) == 0.0
    # the run's epochs, as the loop counts them: 1000 steps over 3 envs are 334 per env, the last epoch shorter
    assert planned_epochs(TrainConfig(total_steps=3000, steps_per_epoch=1000, num_envs=3)) == 3
    assert planned_epochs(TrainConfig(total_steps=60, steps_per_epoch=1000)) == 1


def _rows(run) -> list[dict[str, str]]:
    with open(run / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


def _toy(algo: str, **kw) -> TrainConfig:
    base = {"algo": algo, "env_id": TOY_ENV_ID, "total_steps": 400, "steps_per_epoch": 100, "num_envs": 2,
            "hidden_sizes": (8,), "cost_limit": 2.5, "seed": 1}
    base.update(kw)
    return TrainConfig(**base)


@pytest.mark.parametrize("algo", ["ppo_lag", "p3o"])
def test_progress_logs_the_actor_rate_falling_linearly_to_zero(algo, tmp_path):
    rows = _rows(train(_toy(algo), tmp_path / algo, progress=False))
    lrs = [float(r["charts/actor_lr"]) for r in rows]
    np.testing.assert_allclose(lrs, [2.25e-4, 1.5e-4, 0.75e-4, 0.0], rtol=1e-12, atol=1e-15)
    passes = [float(r["charts/update_passes"]) for r in rows]
    assert max(passes) <= (10 if algo == "p3o" else 40)


def test_p3o_runs_ten_passes_when_kl_does_not_stop_it(tmp_path):
    cfg = _toy("p3o", total_steps=200, algo_config={"target_kl": 1e9})
    rows = _rows(train(cfg, tmp_path / "p3o", progress=False))
    assert [float(r["charts/update_passes"]) for r in rows] == [10.0, 10.0]


def test_natural_gradient_learners_log_no_actor_rate_and_keep_no_actor_optimiser(tmp_path):
    rows = _rows(train(_toy("trpo_pid", total_steps=200), tmp_path / "t", progress=False))
    assert [float(r["charts/actor_lr"]) for r in rows] == [0.0, 0.0]
    learner = make_learner(TrainConfig(algo="cpo", hidden_sizes=(4,)), 3, 2)
    assert learner.actor_optimizer is None and "actor_optimizer" not in learner.state_dict()


def test_normaliser_on_a_constant_feature():
    norm = RunningNormalizer(2)
    norm.update(np.array([[1.0, 0.0]]))
    # one observation seen: it passes unchanged (OmniSafe returns its input while count <= 1)
    np.testing.assert_array_equal(norm(np.array([[7.0, -3.0]])), [[7.0, -3.0]])
    norm.update(np.array([[1.0, 2.0], [1.0, 4.0]]))
    # mean (1, 2); sample variance (0, 4): std (1e-2 floor, 2)
    np.testing.assert_allclose(norm.mean, [1.0, 2.0])
    np.testing.assert_allclose(norm.var, [0.0, 4.0])
    np.testing.assert_allclose(norm(np.array([[1.0, 4.0], [1.02, 0.0], [2.0, 30.0]])),
                               [[0.0, 1.0], [2.0, -1.0], [5.0, 5.0]], rtol=1e-6)


def test_fisher_vector_product_uses_every_observation():
    torch.manual_seed(0)
    learner = make_learner(TrainConfig(algo="trpo", hidden_sizes=(4,)), 3, 2)
    assert learner.config.fvp_sample_freq == 1
    obs = torch.randn(9, 3)
    batch = type("B", (), {"obs": obs})()
    v = torch.randn(sum(p.numel() for p in learner.actor.parameters()))
    torch.testing.assert_close(learner.fvp(batch)(v), fisher_vector_product(learner.actor, obs, 0.1)(v))
    assert not torch.allclose(learner.fvp(batch)(v), fisher_vector_product(learner.actor, obs[::4], 0.1)(v))


def test_jc_is_zero_until_an_episode_ends(tmp_path):
    # 100-step episodes, 50 steps per env and epoch: no episode of the first epoch ends (cut by the rollout)
    cfg = _toy("ppo_lag", total_steps=100, steps_per_epoch=100, env_kwargs={"max_steps": 40})
    rows = _rows(train(cfg, tmp_path / "a", progress=False))
    assert float(rows[0]["charts/episodes"]) == 2.0 and float(rows[0]["costs/jc"]) > 0.0
    cfg = _toy("ppo_lag", total_steps=100, steps_per_epoch=100, env_kwargs={"max_steps": 100})
    rows = _rows(train(cfg, tmp_path / "b", progress=False))
    assert float(rows[0]["charts/episodes"]) == 0.0 and float(rows[0]["costs/jc"]) == 0.0
    assert math.isfinite(float(rows[0]["charts/lambda"]))


def test_jc_reaches_the_hooks_as_an_argument_and_is_not_stored():
    from srpl_sumo.algos.core.buffer import RolloutBatch

    torch.manual_seed(0)
    n = 64
    batch = RolloutBatch(obs=torch.randn(n, 3), act=torch.randn(n, 2), logp=torch.full((n,), -2.0),
                         adv_r=torch.randn(n), adv_c=torch.randn(n), target_r=torch.randn(n), target_c=torch.randn(n))
    steps = {}
    for jc in (0.0, 10.0):  # d = 2.5, distance 2: a reward step, then a cost step
        torch.manual_seed(1)
        learner = make_learner(TrainConfig(algo="crpo", hidden_sizes=(4,), cost_limit=2.5), 3, 2)
        before = [p.detach().clone() for p in learner.actor.parameters()]
        info = learner.update(batch, jc)
        steps[jc] = torch.cat([(p.detach() - b).reshape(-1) for p, b in zip(learner.actor.parameters(), before)])
        assert info["charts/crpo_cost_step"] == float(jc > 4.5)
        assert not hasattr(learner, "jc") and "jc" not in learner.state_dict()
    assert not torch.allclose(steps[0.0], steps[10.0])
