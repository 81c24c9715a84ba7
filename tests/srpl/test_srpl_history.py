"""The S2C's whole-history buffer: per-bin reservoirs keep old states, sample by history frequency, resume."""

import io

import numpy as np
import pytest
import torch

from srpl_sumo.srpl import HistoryBuffer, LabelBuffer, S2CConfig, SRPLAugmenter

N_BINS = 30


def _roundtrip(state):
    f = io.BytesIO()
    torch.save(state, f)
    f.seek(0)
    return torch.load(f, weights_only=True)


def _episodes(rng, n_states, near_first):
    """Step index as feature 0 (who is stored) and label; the first `near_first` states are near violations."""
    t = np.arange(n_states)
    obs = np.stack([t / n_states, rng.random(n_states)], 1).astype(np.float32)
    bins = np.full(n_states, N_BINS - 1)
    bins[:near_first] = t[:near_first] % (N_BINS - 1)
    return obs, bins


def test_buffer_keeps_states_older_than_100k_steps():
    rng = np.random.default_rng(0)
    obs, bins = _episodes(rng, 150_000, near_first=3_000)
    history = HistoryBuffer(20_000, 2, N_BINS, seed=0)
    fifo = LabelBuffer(100_000, 2)
    for i in range(0, obs.shape[0], 150):          # episodes of 150 steps, in time order
        history.add(obs[i:i + 150], bins[i:i + 150])
        fifo.add(obs[i:i + 150], bins[i:i + 150])
    _, fifo_bins = fifo.arrays()
    assert (fifo_bins < N_BINS - 1).sum() == 0     # the FIFO window forgot every near-violation state
    assert int(history.seen.sum()) == 150_000 and int(history.seen[:-1].sum()) == 3_000
    assert len(history) == 3_000 + 20_000          # all rare states + a full far-bin reservoir
    far = history._obs[N_BINS - 1][:20_000, 0].astype(np.float64) * 150_000
    old = far < 50_000                              # states more than 100k steps before the end
    assert 0.28 < old.mean() < 0.39                 # a uniform sample of the whole history holds ~1/3
    assert abs(far.mean() - 75_000) < 3_000
    near_obs, near_bins = history.sample(4096, np.random.default_rng(1))
    assert 0.01 < (near_bins < N_BINS - 1).mean() < 0.03   # the history's label frequency (2%)
    assert near_obs.dtype == np.float32 and history._obs[0].dtype == np.float16


def test_history_buffer_resumes_exactly():
    rng = np.random.default_rng(0)
    obs, bins = _episodes(rng, 3_000, near_first=500)
    a = HistoryBuffer(200, 2, N_BINS, seed=7)
    a.add(obs[:2_000], bins[:2_000])
    b = HistoryBuffer(200, 2, N_BINS, seed=0)
    b.load_state_dict(_roundtrip(a.state_dict()))
    for buf in (a, b):
        buf.add(obs[2_000:], bins[2_000:])
    ra, rb = np.random.default_rng(3), np.random.default_rng(3)
    sa, sb = a.sample(512, ra), b.sample(512, rb)
    assert np.array_equal(sa[0], sb[0]) and np.array_equal(sa[1], sb[1])
    assert np.array_equal(a.seen, b.seen) and len(a) == len(b)
    with pytest.raises(ValueError, match="bins must lie"):
        a.add(obs[:2], np.array([0, N_BINS]))


def test_augmenter_history_resumes_with_its_checkpoint():
    cfg = S2CConfig(hidden=(16,), batch_size=32, updates_per_epoch=3, min_buffer_size=50, bin_capacity=40,
                    heldout_size=200)
    rng = np.random.default_rng(0)
    episodes = [(rng.random((60, 5)).astype(np.float32), (rng.random(60) < 0.05).astype(float)) for _ in range(12)]
    a = SRPLAugmenter(5, cfg, seed=1)
    for obs, costs in episodes[:6]:
        a.add_episode(obs, costs, truncated=False)
    a.update()
    b = SRPLAugmenter.from_state_dict(_roundtrip(a.state_dict()))
    for aug in (a, b):
        for obs, costs in episodes[6:]:
            aug.add_episode(obs, costs, truncated=False)
    da, db = a.update(), b.update()
    assert da == pytest.approx(db, nan_ok=True)
    assert da["buffer_seen"] > da["buffer_size"]   # the reservoirs are thinning the far bin


def test_recent_bin_weights_follow_the_newest_labels_while_states_stay_historic():
    rng = np.random.default_rng(0)
    obs, bins = _episodes(rng, 300_000, near_first=60_000)   # 20 % near violations early, none in the last 240k
    history = HistoryBuffer(20_000, 2, N_BINS, seed=0)
    recent = HistoryBuffer(20_000, 2, N_BINS, seed=0, bin_weights="recent", recent_window=50_000)
    for i in range(0, obs.shape[0], 150):
        history.add(obs[i:i + 150], bins[i:i + 150])
        recent.add(obs[i:i + 150], bins[i:i + 150])
    _, hb = history.sample(20_000, np.random.default_rng(1))
    _, rb = recent.sample(20_000, np.random.default_rng(1))
    assert 0.18 < (hb < N_BINS - 1).mean() < 0.22           # whole run: 60k of 300k
    assert (rb < N_BINS - 1).mean() < 0.02                  # last ~50k states: exp(-240k / 50k) of the weight
    w = recent.bin_weights()
    assert w.sum() == pytest.approx(1.0) and w[:-1].sum() == pytest.approx(
        np.exp(-240_000 / 50_000) * (1 - np.exp(-60_000 / 50_000)) / (1 - np.exp(-300_000 / 50_000)), rel=0.02)
    # the same reservoirs: every early near-violation state stays stored either way
    assert len(recent) == len(history) and np.array_equal(recent.seen, history.seen)
    b = HistoryBuffer(20_000, 2, N_BINS, seed=5, bin_weights="recent", recent_window=50_000)
    b.load_state_dict(_roundtrip(recent.state_dict()))
    assert np.array_equal(b.recent, recent.recent)
    sa, sb = recent.sample(256, np.random.default_rng(4)), b.sample(256, np.random.default_rng(4))
    assert np.array_equal(sa[0], sb[0]) and np.array_equal(sa[1], sb[1])
    with pytest.raises(ValueError, match="bin_weights"):
        HistoryBuffer(10, 2, N_BINS, bin_weights="newest")


def test_heldout_buffer_keeps_episode_ids_through_wrap_and_checkpoint():
    buf = LabelBuffer(5, 1)
    for episode in range(4):
        buf.add(np.full((2, 1), episode, np.float32), np.zeros(2, np.int64), episode)
    obs, _ = buf.arrays()
    assert buf.groups().tolist() == [1, 2, 2, 3, 3] == obs[:, 0].astype(int).tolist()
    again = LabelBuffer(5, 1)
    again.load_state_dict(_roundtrip(buf.state_dict()))
    assert again.groups().tolist() == buf.groups().tolist()
    old = {k: v for k, v in buf.state_dict().items() if k != "groups"}  # saved before ids were kept
    again.load_state_dict(old)
    assert again.groups().tolist() == [-1] * 5
