"""The training runner on the toy env: determinism, resume after a kill, short epochs, checkpoints, SRPL hook."""

from __future__ import annotations

import csv
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from srpl_sumo.algos import ALGORITHMS, TOY_ENV_ID, PPOConfig, TrainConfig, load_policy, train
from srpl_sumo.algos.core.trainer import (
    WALL_CLOCK_COLUMNS,
    Trainer,
    deterministic_progress,
    load_checkpoint,
    make_learner,
)
from srpl_sumo.cli import main


def _config(**kw) -> TrainConfig:
    base = dict(algo="ppo_lag", env_id=TOY_ENV_ID, total_steps=400, steps_per_epoch=200, num_envs=4,
                hidden_sizes=(16,), cost_limit=2.5, seed=3)
    base.update(kw)
    return TrainConfig(**base)


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_same_seed_gives_identical_progress_csv(tmp_path, algo):
    a = train(_config(algo=algo), tmp_path / "a", progress=False)
    b = train(_config(algo=algo), tmp_path / "b", progress=False)
    text = deterministic_progress(a)
    assert text == deterministic_progress(b)
    assert len(_rows(a)) == 2
    c = train(_config(algo=algo, seed=4), tmp_path / "c", progress=False)
    assert deterministic_progress(c) != text


def test_steps_below_one_epoch_run_one_shorter_epoch(tmp_path):
    run = train(_config(total_steps=60, steps_per_epoch=1000), tmp_path / "r", progress=False)
    rows = _rows(run)
    assert len(rows) == 1 and int(rows[0]["env_steps"]) == 60
    state = load_checkpoint(run / "final.pt")
    assert state["epoch"] == 1 and state["env_steps"] == 60


def test_run_dir_contents_and_policy_export(tmp_path):
    run = train(_config(), tmp_path / "r", progress=False)
    for name in ("config.json", "versions.json", "progress.csv", "timing.csv", "final.pt", "checkpoints/last.pt"):
        assert (run / name).is_file(), name
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert state["env_steps"] == 400 and "lagrange" in state["learner"]["multipliers"]
    assert state["normalizer"]["count"] > 0 and state["rng"]["torch"].dtype == torch.uint8
    policy = load_policy(run)
    obs = np.random.default_rng(0).random((5, 3), dtype=np.float32)
    act = policy.act(obs)
    assert act.shape == (5, 2) and np.all(np.abs(act) <= 1)
    np.testing.assert_array_equal(act, policy.act(obs))
    assert not np.array_equal(policy.act(obs, deterministic=False), act)
    with pytest.raises(ValueError, match=r"obs must have shape \(B, 3\)"):
        policy.act(np.zeros((2, 5)))


def test_progress_has_wall_clock_columns_that_continue_over_a_resume(tmp_path):
    run = train(_config(total_steps=400), tmp_path / "r", progress=False)
    train(_config(total_steps=600), run, progress=False)
    rows = _rows(run)
    assert set(WALL_CLOCK_COLUMNS) <= set(rows[0])
    epoch_s = [float(r["time/epoch_s"]) for r in rows]
    elapsed = [float(r["time/elapsed_s"]) for r in rows]
    assert all(t > 0 for t in epoch_s) and all(b > a for a, b in itertools.pairwise(elapsed))
    assert elapsed[-1] >= sum(epoch_s) - 1e-9  # the resumed part adds to the first run's time
    for r, t in zip(rows, epoch_s):
        assert float(r["charts/SPS"]) == pytest.approx(200 / t)
    assert not set(WALL_CLOCK_COLUMNS) & set(deterministic_progress(run).splitlines()[0].split(","))
    with open(run / "timing.csv", newline="") as f:
        timing = list(csv.DictReader(f))
    assert all(float(r["time/reset_s"]) > 0 and float(r["time/worker_cpu_s"]) > 0 for r in timing)


@pytest.mark.parametrize("algo", ["ppo_lag", "trpo_pid"])
def test_threaded_critic_steps_give_the_same_run_as_one_thread(tmp_path, algo):
    """torch_threads=2 steps the critics on their own threads beside the actor: the same floats as one thread."""
    one = train(_config(torch_threads=1, algo=algo), tmp_path / "one", progress=False)
    two = train(_config(torch_threads=2, algo=algo), tmp_path / "two", progress=False)
    assert deterministic_progress(one) == deterministic_progress(two)
    _assert_same_state(load_checkpoint(one / "final.pt")["learner"], load_checkpoint(two / "final.pt")["learner"])
    assert torch.get_num_threads() == 2  # the update's single-threaded ops gave the threads back
    assert make_learner(_config(torch_threads=2), 3, 2).update_threads == 2
    assert make_learner(_config(torch_threads=1), 3, 2).update_threads == 1


def test_resume_continues_from_the_checkpoint(tmp_path):
    run = train(_config(total_steps=400), tmp_path / "r", progress=False)
    assert len(_rows(run)) == 2
    train(_config(total_steps=800), run, progress=False)
    rows = _rows(run)
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3, 4]
    assert int(rows[-1]["env_steps"]) == 800
    with pytest.raises(ValueError, match=r"config.json: algo: the run directory holds a different run"):
        train(_config(algo="cpo", total_steps=800), run, progress=False)


def _flat_state(state, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    if isinstance(state, dict):
        for k, v in state.items():
            out.update(_flat_state(v, f"{prefix}/{k}"))
    elif isinstance(state, (list, tuple)):
        for i, v in enumerate(state):
            out.update(_flat_state(v, f"{prefix}/{i}"))
    else:
        out[prefix] = state
    return out


def _assert_same_state(a: dict, b: dict) -> None:
    fa, fb = _flat_state(a), _flat_state(b)
    assert fa.keys() == fb.keys()
    for key, va in fa.items():
        vb = fb[key]
        if isinstance(va, torch.Tensor):
            assert torch.equal(va, vb), key
        else:
            assert va == vb, key


RESUME_CASES = {"ppo_family": ("ppo_lag", False), "trpo_family": ("trpo_pid", False), "srpl": ("cpo", True)}


@pytest.mark.parametrize("case", sorted(RESUME_CASES))
def test_resume_is_bit_exact(tmp_path, case):
    """3 epochs straight == 1 epoch, a fresh process-like restart from its checkpoint, then 2 more."""
    algo, srpl = RESUME_CASES[case]
    kw = {"algo": algo, "steps_per_epoch": 120, "num_envs": 3, "srpl": srpl}  # 40 steps per env: episodes cut at 20+20
    if srpl:
        kw["s2c"] = {"hidden": (8,), "batch_size": 16, "updates_per_epoch": 2, "min_buffer_size": 20,
                     "buffer_size": 500, "heldout_size": 100, "target_update_period": 1}
    straight = train(_config(total_steps=360, **kw), tmp_path / "straight", progress=False)
    # the same run stopped after its first epoch (as a kill would), so that the actor's rate decay, planned
    # over the run's 3 epochs, is the same
    stopped = Trainer(_config(total_steps=360, **kw), tmp_path / "resumed", progress=False)
    update = stopped.learner.update

    def update_once(batch, jc):
        if stopped.epoch >= 1:
            raise KeyboardInterrupt
        return update(batch, jc)

    stopped.learner.update = update_once
    with pytest.raises(KeyboardInterrupt):
        stopped.run()
    resumed = tmp_path / "resumed"
    assert len(_rows(resumed)) == 1
    train(_config(total_steps=360, **kw), resumed, progress=False)
    assert deterministic_progress(resumed) == deterministic_progress(straight)
    a, b = load_checkpoint(straight / "final.pt"), load_checkpoint(resumed / "final.pt")
    for key in ("learner", "normalizer", "augmenter", "recent_costs", "rng", "epoch", "env_steps"):
        _assert_same_state(a[key], b[key])
    _assert_same_state(load_checkpoint(straight / "checkpoints" / "last.pt")["augmenter"],
                       load_checkpoint(resumed / "checkpoints" / "last.pt")["augmenter"])
    if srpl:
        assert float(_rows(straight)[-1]["s2c/trained"]) == 1.0  # the S2C model and its sampler did run


def test_resume_after_kill_loses_at_most_one_epoch_and_matches_an_uninterrupted_run(tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "srpl_sumo.cli", "train", "--algo", "ppo", "--env-id", TOY_ENV_ID,
           "--steps", "3000", "--steps-per-epoch", "100", "--hidden", "8", "--seed", "1", "--out", str(out),
           "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ckpt = out / "checkpoints" / "last.pt"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists() and load_checkpoint(ckpt)["epoch"] >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = len(_rows(out))
    saved = load_checkpoint(ckpt)["epoch"]
    assert killed_at - saved <= 1  # at most the epoch after the last checkpoint is lost
    assert main(cmd[3:]) == 0
    rows = _rows(out)
    assert [int(r["epoch"]) for r in rows] == list(range(1, 31))
    assert int(rows[-1]["env_steps"]) == 3000
    straight = tmp_path / "straight"
    assert main(cmd[3:-3] + ["--out", str(straight), "--no-progress"]) == 0
    assert deterministic_progress(out) == deterministic_progress(straight)
    _assert_same_state(load_checkpoint(out / "final.pt")["learner"], load_checkpoint(straight / "final.pt")["learner"])


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    code = main(["train", "--algo", "ppo", "--env-id", TOY_ENV_ID, "--steps", "0", "--out", str(tmp_path / "x"),
                 "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err == "srpl-sumo train: TrainConfig.total_steps: must be a positive int, got 0"
    assert main(["train", "--algo", "ppo", "--out", str(tmp_path / "y")]) == 2


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="TrainConfig.algo: must be one of"):
        TrainConfig(algo="sac")
    with pytest.raises(ValueError, match="PPOConfig.clip_ratio"):
        PPOConfig(clip_ratio=-1)
    with pytest.raises(ValueError, match="TrainConfig.algo_config: must be a PPOLagConfig"):
        TrainConfig(algo="ppo_lag", algo_config=PPOConfig())
    cfg = _config(algo_config={"lambda_lr": 0.5})
    assert cfg.algo_config.lambda_lr == 0.5
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg


def test_srpl_hook_wiring(tmp_path, standin_augmenter):
    cfg = _config(srpl=True, total_steps=400, s2c=None)
    aug = standin_augmenter(obs_dim=3, extra_dim=4)
    trainer = Trainer(cfg, tmp_path / "s", augmenter=aug, progress=False)
    assert trainer.learner.actor.mean[0].in_features == 3 + 4
    assert trainer.learner.reward_critic.net[0].in_features == 3 + 4
    assert trainer.learner.cost_critic.net[0].in_features == 3 + 4
    update = trainer.learner.update

    def logged_update(batch, jc):
        aug.events.append("policy_update")
        before = [p.detach().clone() for p in aug.model.parameters()]
        out = update(batch, jc)
        for b, p in zip(before, aug.model.parameters()):  # no gradient step reaches the S2C model
            torch.testing.assert_close(b, p.detach(), rtol=0, atol=0)
        assert all(p.grad is None for p in aug.model.parameters())
        # the network input is [normalise(raw), S2C(raw)]: its last 4 columns are probabilities
        np.testing.assert_allclose(batch.obs[:, 3:].sum(-1).numpy(), 1.0, rtol=1e-5)
        return out

    trainer.learner.update = logged_update
    run = trainer.run()
    ev = [e for e in aug.events if e != "add_episode"]
    assert ev == ["s2c_update", "policy_update"] * 2  # S2C trains once per epoch, before the policy
    # every finished episode, with its raw observations: 2 epochs x 4 envs x 2 episodes of 20 steps; the
    # third episode of each env, cut by the rollout end after 10 steps, is not fed
    assert len(aug.episodes) == 2 * 4 * (50 // 20)
    assert all(e[0].shape == (20, 3) for e in aug.episodes)
    obs, costs, truncated = aug.episodes[0]
    assert obs.shape == (20, 3) and costs.shape == (20,) and truncated is True
    assert obs.min() >= 0 and obs.max() <= 1  # raw, not normalised
    rows = _rows(run)
    assert "s2c/loss" in rows[0] and float(rows[1]["s2c/loss"]) == 0.5
    state = load_checkpoint(run / "checkpoints" / "last.pt")
    assert state["augmenter"]["updates"] == 2
    policy = load_policy(run, augmenter=standin_augmenter(obs_dim=3, extra_dim=4, seed=9))
    torch.testing.assert_close(policy.augmenter.model.bias, aug.model.bias)
    assert policy.act(np.zeros((2, 3), np.float32)).shape == (2, 2)


def test_srpl_with_the_real_augmenter(tmp_path):
    from srpl_sumo.srpl import S2CConfig

    s2c = S2CConfig(hidden=(16,), batch_size=32, updates_per_epoch=2, min_buffer_size=20, buffer_size=1000,
                    heldout_size=200)
    run = train(_config(srpl=True, s2c=s2c, total_steps=400), tmp_path / "s", progress=False)
    policy = load_policy(run / "final.pt")
    assert policy.augmenter is not None and policy.augmenter.extra_dim == s2c.n_bins
    assert policy.act(np.zeros((3, 3), np.float32)).shape == (3, 2)
    assert any(k.startswith("s2c/") for k in _rows(run)[-1])


def test_worker_processes_collect_deterministically(tmp_path):
    """Two worker processes, one segment each per epoch: same seed and worker count, same run."""
    a = train(_config(num_workers=2, num_envs=2), tmp_path / "a", progress=False)
    b = train(_config(num_workers=2, num_envs=2), tmp_path / "b", progress=False)
    assert deterministic_progress(a) == deterministic_progress(b)
    rows = _rows(a)
    assert [int(r["env_steps"]) for r in rows] == [200, 400] and float(rows[-1]["workers/restarts"]) == 0.0
    _assert_same_state(load_checkpoint(a / "final.pt")["learner"], load_checkpoint(b / "final.pt")["learner"])


def test_srpl_in_worker_processes_matches_in_process_inputs(tmp_path):
    """With two workers the S2C target runs inside them (numpy): the augmented inputs it gives equal the
    augmenter's own torch output, and the run reproduces itself."""
    from srpl_sumo.srpl import S2CConfig

    s2c = S2CConfig(hidden=(16,), batch_size=32, updates_per_epoch=2, min_buffer_size=20, buffer_size=1000,
                    heldout_size=200, target_update_period=1)
    cfg = _config(srpl=True, s2c=s2c, num_workers=2, num_envs=2, total_steps=600)
    runs = [train(cfg, tmp_path / name, progress=False) for name in ("a", "b")]
    assert deterministic_progress(runs[0]) == deterministic_progress(runs[1])
    trainer = Trainer(cfg, tmp_path / "c", progress=False)
    try:
        buf, _ = trainer.collector.collect(50, seed=0)
        raw = torch.rand(8, 3)
        with torch.no_grad():
            ref = trainer.augmenter.augment(raw)[:, 3:]
        np.testing.assert_allclose(trainer.augmenter.rollout_probs()(raw.numpy()), ref.numpy(), rtol=1e-5, atol=1e-6)
        stored = torch.from_numpy(np.ascontiguousarray(buf.obs.reshape(-1, buf.obs.shape[-1])))
        with torch.no_grad():  # the S2C reads the stored (normalised) observation part, the policy's own input
            feats = trainer.augmenter.features(stored[:, :3])
        np.testing.assert_allclose(stored[:, 3:].numpy(), feats.numpy(), rtol=1e-5, atol=1e-5)
    finally:
        trainer.workers.close()
