"""S2C training, augmentation and checkpoints, on real torch."""

import io

import numpy as np
import pytest
import torch

from srpl_sumo.srpl import (
    LabelBuffer,
    S2CConfig,
    SRPLAugmenter,
    expected_calibration_error,
    majority_margin_p,
    plot_episode_prediction,
    steps_to_cost_labels,
    top1_accuracy,
    violation_auroc,
)

OBS_DIM = 16


def synthetic_episode(rng, n_steps=200, obs_dim=OBS_DIM):
    """Costs at random gaps; feature 0 encodes the true steps-to-cost bin (with jitter), the rest is noise."""
    costs = np.zeros(n_steps)
    t = int(rng.integers(0, 80))
    while t < n_steps:
        costs[t] = 1.0
        t += int(rng.integers(1, 90))
    bins = steps_to_cost_labels(costs)
    obs = rng.random((n_steps, obs_dim)).astype(np.float32)
    obs[:, 0] = 4.0 * (bins + 0.5 + rng.uniform(-0.2, 0.2, n_steps)) / 30
    return obs, costs


def small_config(**kw):
    return S2CConfig(**{"min_buffer_size": 200, "updates_per_epoch": 20, "batch_size": 64, "buffer_size": 5_000,
                        "heldout_size": 1_000, **kw})


def fill(aug, seed, episodes=20, n_steps=100):
    rng = np.random.default_rng(seed)
    for k in range(episodes):
        obs, costs = synthetic_episode(rng, n_steps, aug.obs_dim)
        aug.add_episode(obs, costs, truncated=bool(k % 3 == 0))


def test_s2c_learns_known_steps_to_cost_function():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = S2CConfig(min_buffer_size=1_000, updates_per_epoch=100, batch_size=256, target_update_period=1)
        aug = SRPLAugmenter(OBS_DIM, cfg, seed=0)
        fill(aug, seed=1, episodes=100, n_steps=200)
        for _ in range(10):
            diag = aug.update()
        rng = np.random.default_rng(123)
        test = [synthetic_episode(rng) for _ in range(20)]
        obs = np.concatenate([o for o, _ in test])
        labels = np.concatenate([steps_to_cost_labels(c) for _, c in test])
        probs = aug.probs(torch.from_numpy(obs)).numpy()
    finally:
        torch.set_num_threads(threads)
    accuracy = top1_accuracy(probs, labels)
    majority = np.bincount(labels).max() / labels.size
    assert accuracy >= 0.9, (accuracy, diag)
    assert majority < 0.3
    assert diag["accuracy"] >= 0.9 and diag["loss"] < 0.5 and diag["majority_accuracy"] < 0.3
    assert diag["target_accuracy"] == diag["accuracy"]  # period 1: the target is the online model
    assert diag["target_auroc"] > 0.9 and diag["target_skill"] > 0.5, diag
    assert 0 < diag["near_share"] < 1


def test_ece_hand_example():
    probs = np.array([[0.9, 0.1], [0.8, 0.2], [0.3, 0.7], [0.4, 0.6]])
    labels = np.array([0, 1, 1, 1])
    # confidences 0.9, 0.8 | 0.7 | 0.6 in 10 bins: (0.8,0.9] holds 0.9 (correct), (0.7,0.8] 0.8 (wrong),
    # (0.6,0.7] 0.7 (correct), (0.5,0.6] 0.6 (correct)
    expected = (abs(1 - 0.9) + abs(0 - 0.8) + abs(1 - 0.7) + abs(1 - 0.6)) / 4
    assert expected_calibration_error(probs, labels) == pytest.approx(expected)
    # one confidence bin: |mean accuracy - mean confidence|
    assert expected_calibration_error(probs, labels, n_conf_bins=1) == pytest.approx(abs(0.75 - 0.75))
    assert expected_calibration_error(np.array([[1.0, 0.0]]), np.array([0])) == pytest.approx(0.0)
    assert top1_accuracy(probs, labels) == pytest.approx(0.75)


def test_violation_auroc_hand_example():
    # 3 bins, the last = no violation ahead; scores 1 - p(last): near states 0.9, 0.6; far states 0.6, 0.1
    probs = np.array([[0.5, 0.4, 0.1], [0.3, 0.3, 0.4], [0.2, 0.4, 0.4], [0.05, 0.05, 0.9]])
    labels = np.array([0, 1, 2, 2])
    near = [0.9, 0.6]
    far = [0.6, 0.1]
    pairs = [1.0 if a > b else 0.5 if a == b else 0.0 for a in near for b in far]  # a tie counts one half
    assert violation_auroc(probs, labels) == pytest.approx(np.mean(pairs))
    assert violation_auroc(probs, np.array([2, 2, 2, 2])) != violation_auroc(probs, np.array([2, 2, 2, 2]))  # NaN
    assert violation_auroc(probs[::-1], labels) < 0.5  # reversed ranking is worse than chance


def test_augment_grows_by_n_bins_and_is_detached():
    aug = SRPLAugmenter(OBS_DIM, small_config(p_input="raw"), seed=0)
    assert aug.extra_dim == 30
    for batch in (1, 7, 100):   # numpy fast path and torch path
        policy_obs = torch.randn(batch, OBS_DIM, requires_grad=True)
        raw = torch.rand(batch, OBS_DIM)
        out = aug.augment(policy_obs, raw)
        assert out.shape == (batch, OBS_DIM + 30)
        assert torch.equal(out[:, :OBS_DIM], policy_obs.detach())
        assert torch.allclose(out[:, OBS_DIM:], aug.target.probs(raw).detach(), atol=1e-6)
        assert torch.allclose(out[:, OBS_DIM:].sum(-1), torch.ones(batch), atol=1e-5)
        policy = torch.nn.Linear(OBS_DIM + 30, 2)
        (policy(out) ** 2).sum().backward()
        assert policy_obs.grad is not None
        assert all(p.grad is None for p in aug.model.parameters())
        assert all(p.grad is None for p in aug.target.parameters())
    assert aug.augment(torch.rand(OBS_DIM)).shape == (OBS_DIM + 30,)
    assert aug.augment(torch.rand(3, 4, OBS_DIM)).shape == (3, 4, OBS_DIM + 30)
    with pytest.raises(ValueError, match="last dim"):
        aug.probs(torch.rand(2, OBS_DIM + 1))


def test_policy_update_leaves_s2c_unchanged():
    aug = SRPLAugmenter(OBS_DIM, small_config(), seed=0)
    before = {k: v.clone() for k, v in aug.state_dict(include_buffers=False)["model"].items()}
    policy = torch.nn.Linear(OBS_DIM + aug.extra_dim, 2)
    opt = torch.optim.SGD(policy.parameters(), lr=0.1)
    for _ in range(3):
        loss = policy(aug.augment(torch.randn(64, OBS_DIM))).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = aug.state_dict(include_buffers=False)
    assert all(torch.equal(before[k], after["model"][k]) for k in before)
    assert all(torch.equal(before[k], after["target"][k]) for k in before)


def test_update_waits_for_min_buffer_then_copies_target_on_first_trained_round_and_every_k():
    aug = SRPLAugmenter(OBS_DIM, small_config(min_buffer_size=500, target_update_period=2, heldout_every=3), seed=0)
    fill(aug, seed=0, episodes=3, n_steps=100)     # 2 train episodes (200 states) + 1 held out
    target0 = {k: v.clone() for k, v in aug.target.state_dict().items()}
    diag = aug.update()
    assert diag["trained"] == 0.0 and np.isnan(diag["train_loss"]) and diag["heldout_size"] == 100
    assert diag["target_updated"] == 0.0
    fill(aug, seed=1, episodes=10, n_steps=100)
    d1 = aug.update()                              # the first trained round copies the target
    assert d1["trained"] == 1.0 and d1["target_updated"] == 1.0 and d1["target_age"] == 0.0
    assert all(torch.equal(aug.model.state_dict()[k], v) for k, v in aug.target.state_dict().items())
    assert not all(torch.equal(target0[k], v) for k, v in aug.target.state_dict().items())
    assert d1["target_accuracy"] == d1["accuracy"] and np.isfinite(d1["target_ece"])
    copied = {k: v.clone() for k, v in aug.target.state_dict().items()}
    d2 = aug.update()                              # round 2: kept; the diagnostics tell target from online
    assert d2["target_updated"] == 0.0 and d2["target_age"] == 1.0
    assert all(torch.equal(copied[k], v) for k, v in aug.target.state_dict().items())
    assert d2["target_loss"] == pytest.approx(d1["loss"], abs=0.05) and d2["loss"] != d2["target_loss"]
    d3 = aug.update()                              # round 3 = 1 + K
    assert d3["target_updated"] == 1.0
    x = torch.rand(1, OBS_DIM)
    assert torch.allclose(aug.probs(x), aug.model.probs(x).detach(), atol=1e-6)


def test_a_one_round_run_trains_and_its_policy_sees_a_trained_target(tmp_path):
    """A run with a single trained S2C round (short runs, the issue's 4-epoch case) still hands the policy a
    trained target: its features differ from the untrained model's."""
    aug = SRPLAugmenter(OBS_DIM, small_config(min_buffer_size=200, target_update_period=5), seed=0)
    x = torch.rand(5, OBS_DIM)
    before = aug.features(x).clone()
    fill(aug, seed=0, episodes=5, n_steps=100)
    assert aug.update()["target_updated"] == 1.0
    assert not torch.allclose(before, aug.features(x), atol=1e-3)


def test_mask_mode_drops_censored_states():
    safe = SRPLAugmenter(OBS_DIM, small_config(truncation="safe", buffer="fifo"), seed=0)
    mask = SRPLAugmenter(OBS_DIM, small_config(truncation="mask", buffer="fifo"), seed=0)
    obs = np.random.default_rng(0).random((40, OBS_DIM)).astype(np.float32)
    costs = np.zeros(40)
    costs[5] = 1.0
    for aug in (safe, mask):
        aug.add_episode(obs, costs, truncated=True)
        aug.add_episode(obs, costs, truncated=False)
    assert len(safe.buffer) == 80
    assert len(mask.buffer) == 40 + 6          # the truncated copy keeps only steps 0..5
    _, bins = mask.buffer.arrays()
    assert np.array_equal(bins[:6], steps_to_cost_labels(costs)[:6])


def test_add_episode_rejects_bad_shapes():
    aug = SRPLAugmenter(OBS_DIM, small_config(), seed=0)
    with pytest.raises(ValueError, match="raw_obs must be"):
        aug.add_episode(np.zeros((5, OBS_DIM + 1)), np.zeros(5), False)
    with pytest.raises(ValueError, match="costs must be"):
        aug.add_episode(np.zeros((5, OBS_DIM)), np.zeros(4), False)
    with pytest.raises(ValueError, match="NaN"):
        aug.add_episode(np.full((5, OBS_DIM), np.nan), np.zeros(5), False)


def _roundtrip(state):
    f = io.BytesIO()
    torch.save(state, f)
    f.seek(0)
    return torch.load(f, weights_only=True)


def test_state_dict_roundtrip_resumes_training_exactly():
    a = SRPLAugmenter(OBS_DIM, small_config(), seed=3)
    fill(a, seed=0)
    a.update()
    b = SRPLAugmenter.from_state_dict(_roundtrip(a.state_dict()))
    x = torch.rand(5, OBS_DIM)
    assert torch.equal(a.probs(x), b.probs(x))
    fill(a, seed=9, episodes=4)
    fill(b, seed=9, episodes=4)
    da, db = a.update(), b.update()
    assert da == db
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k])
    # a policy-only checkpoint has no buffers but the same target model
    c = SRPLAugmenter.from_state_dict(_roundtrip(a.state_dict(include_buffers=False)))
    assert len(c.buffer) == 0 and torch.equal(c.probs(x), a.probs(x))
    with pytest.raises(ValueError, match="obs_dim"):
        SRPLAugmenter(OBS_DIM + 1, small_config()).load_state_dict(a.state_dict())
    with pytest.raises(ValueError, match="bins"):
        SRPLAugmenter(OBS_DIM, small_config(horizon=20)).load_state_dict(a.state_dict())


def test_training_is_deterministic_for_a_seed():
    def run(seed):
        aug = SRPLAugmenter(OBS_DIM, small_config(), seed=seed)
        fill(aug, seed=0)
        diags = [aug.update() for _ in range(2)]
        return diags, aug.model.state_dict()

    (d1, m1), (d2, m2), (_, m3) = run(5), run(5), run(6)
    assert d1 == d2 and all(torch.equal(m1[k], m2[k]) for k in m1)
    assert not all(torch.equal(m1[k], m3[k]) for k in m1)


def test_buffer_is_fifo_and_wraps():
    buf = LabelBuffer(5, 2)
    for i in range(3):
        buf.add(np.full((3, 2), i, dtype=np.float32), np.full(3, i))
    obs, bins = buf.arrays()
    assert len(buf) == 5 and np.array_equal(bins, [1, 1, 2, 2, 2]) and np.array_equal(obs[:, 0], bins)
    buf.add(np.arange(14, dtype=np.float32).reshape(7, 2), np.arange(7))
    assert np.array_equal(buf.arrays()[1], [2, 3, 4, 5, 6])
    other = LabelBuffer(5, 2)
    other.load_state_dict(_roundtrip(buf.state_dict()))
    rng1, rng2 = np.random.default_rng(0), np.random.default_rng(0)
    assert np.array_equal(buf.sample(8, rng1)[1], other.sample(8, rng2)[1])
    smaller = LabelBuffer(3, 2)
    smaller.load_state_dict(buf.state_dict())
    assert np.array_equal(smaller.arrays()[1], [4, 5, 6])


@pytest.mark.parametrize("field, value", [("horizon", 0), ("bin_size", 61), ("hidden", ()), ("lr", -1.0),
                                          ("truncation", "drop"), ("heldout_every", 1), ("batch_size", 2.5),
                                          ("buffer", "all"), ("bin_capacity", 0), ("p_input", "logit"),
                                          ("s2c_input", "scaled")])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=f"S2CConfig.{field}"):
        S2CConfig(**{field: value})


def test_fifo_min_buffer_must_fit():
    with pytest.raises(ValueError, match="S2CConfig.min_buffer_size"):
        S2CConfig(buffer="fifo", min_buffer_size=10**9)


def test_config_defaults_follow_the_study():
    cfg = S2CConfig()
    assert (cfg.horizon, cfg.bin_size, cfg.hidden, cfg.n_bins) == (60, 2, (256, 256, 128), 30)
    assert S2CConfig(hidden=[64, 32]).hidden == (64, 32)


def test_plot_episode_prediction_writes_png_and_pdf(tmp_path):
    aug = SRPLAugmenter(OBS_DIM, small_config(), seed=0)
    obs, costs = synthetic_episode(np.random.default_rng(0), 120)
    probs = aug.probs(torch.from_numpy(obs)).numpy()
    labels = steps_to_cost_labels(costs, truncated=True, truncation="mask")
    png, pdf = plot_episode_prediction(probs, labels, tmp_path / "episode", costs=costs, title="test")
    assert png.suffix == ".png" and pdf.suffix == ".pdf"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pdf.read_bytes()[:5] == b"%PDF-"
    with pytest.raises(ValueError, match="true_bins"):
        plot_episode_prediction(probs, labels[:-1], tmp_path / "bad")


def test_majority_margin_p_pairs_by_episode():
    n_bins = 3
    labels = np.array([2, 2, 0, 2, 0, 2] * 20)
    groups = np.repeat(np.arange(20), 6)
    sure = np.eye(n_bins)[labels]                          # always right: beats "always bin 2" in every episode
    majority = np.eye(n_bins)[np.full(labels.size, 2)]     # the majority guess itself: no episode differs
    assert majority_margin_p(sure, labels, groups) < 1e-3
    assert majority_margin_p(majority, labels, groups) == 1.0
    wrong = np.eye(n_bins)[np.where(labels == 2, 1, 0)]    # loses the majority's states everywhere
    assert majority_margin_p(wrong, labels, groups) > 0.99
    # one lucky episode among 20 is not "above the majority": the episode is the unit, not the state
    lucky = majority.copy()
    lucky[:6] = sure[:6]
    assert majority_margin_p(lucky, labels, groups) > 0.05
    assert np.isnan(majority_margin_p(sure, labels, np.full(labels.size, -1)))
    # the total decides, not the typical episode: one state won in each of 19 episodes, 30 lost in the 20th
    labels = np.concatenate([np.tile([0, 1, 1], 19), np.ones(30, np.int64)])
    groups = np.concatenate([np.repeat(np.arange(19), 3), np.full(30, 19)])
    probs = np.eye(2)[np.concatenate([np.tile([0, 1, 1], 19), np.zeros(30, np.int64)])]
    assert top1_accuracy(probs, labels) < np.mean(labels == 1)      # below the majority bin overall
    assert majority_margin_p(probs, labels, groups) > 0.5


def test_evaluate_reports_the_episode_paired_margin_test():
    cfg = S2CConfig(horizon=10, hidden=(32,), batch_size=64, updates_per_epoch=300, min_buffer_size=100,
                    heldout_every=2)
    aug = SRPLAugmenter(2, cfg, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(60):                                    # feature 0 = steps left to a crash at the end
        t = int(rng.integers(20, 40))
        left = np.arange(t - 1, -1, -1)
        obs = np.stack([left / 10.0, rng.random(t)], 1).astype(np.float32)
        aug.add_episode(obs, (left == 0).astype(float), truncated=False)
    d = aug.update()
    assert d["heldout_episodes"] == 30
    assert d["accuracy"] > d["majority_accuracy"] and d["margin_p"] < 0.01, d
    assert d["target_margin_p"] == pytest.approx(d["margin_p"])   # copied on this first trained round
