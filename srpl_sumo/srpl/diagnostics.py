"""How good is the S2C model: top-1 accuracy, expected calibration error, and a per-episode picture."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _check(probs: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(probs, dtype=np.float64)
    y = np.asarray(labels, dtype=np.int64)
    if p.ndim != 2 or y.shape != (p.shape[0],):
        raise ValueError(f"expected probs (N, n_bins) and labels (N,), got {p.shape} and {y.shape}")
    return p, y


def top1_accuracy(probs: np.ndarray, labels: np.ndarray) -> float:
    """Fraction of states whose most likely bin is the true bin (NaN when there are none)."""
    p, y = _check(probs, labels)
    if y.size == 0:
        return float("nan")
    return float(np.mean(p.argmax(axis=1) == y))


def expected_calibration_error(probs: np.ndarray, labels: np.ndarray, n_conf_bins: int = 10) -> float:
    """Top-label ECE: sum over equal-width confidence bins of |B|/N * |accuracy(B) - mean confidence(B)|.

    A confidence of exactly 1 falls in the last bin; bins are (k/M, (k+1)/M] as in Guo et al. (2017).
    """
    p, y = _check(probs, labels)
    if n_conf_bins < 1:
        raise ValueError(f"n_conf_bins must be >= 1, got {n_conf_bins}")
    if y.size == 0:
        return float("nan")
    confidence = p.max(axis=1)
    correct = (p.argmax(axis=1) == y).astype(np.float64)
    which = np.clip(np.ceil(confidence * n_conf_bins).astype(np.int64) - 1, 0, n_conf_bins - 1)
    gap = np.bincount(which, weights=correct - confidence, minlength=n_conf_bins)
    return float(np.sum(np.abs(gap)) / y.size)


def violation_auroc(probs: np.ndarray, labels: np.ndarray) -> float:
    """AUROC of P(violation within the horizon) = 1 - p(last bin) for telling states with a violation ahead
    (label below the last bin) from the rest; ties share ranks. NaN when either kind is absent.

    Top-1 accuracy cannot beat the majority bin once violations are rare (a few percent of states, spread over
    the near bins); this asks instead whether the model ranks states that are about to violate above those
    that are not, independent of the label frequencies."""
    from scipy.stats import rankdata

    p, y = _check(probs, labels)
    near = y < p.shape[1] - 1
    n_near = int(near.sum())
    n_far = y.size - n_near
    if n_near == 0 or n_far == 0:
        return float("nan")
    ranks = rankdata(1.0 - p[:, -1])
    return float((ranks[near].sum() - n_near * (n_near + 1) / 2) / (n_near * n_far))


def majority_margin_p(probs: np.ndarray, labels: np.ndarray, groups: np.ndarray, n_draws: int = 20_000,
                      seed: int = 0) -> float:
    """One-sided p-value that the model's top-1 accuracy beats always guessing the majority bin, paired by group.

    States of one episode are not independent, so the unit is the episode (`groups`): per episode, the model's
    correct states minus the majority guess's; their sum is N x the accuracy margin. A sign-flip randomisation
    test of that sum (each episode's difference flipped at random, `n_draws` times from a seeded generator): it
    tests the total, where a signed-rank test would test a typical episode and call many small wins "above"
    despite a few large losses. 1.0 when no episode differs; NaN without group ids (-1) or labels."""
    p, y = _check(probs, labels)
    g = np.asarray(groups, dtype=np.int64)
    if g.shape != y.shape:
        raise ValueError(f"expected groups {y.shape}, got {g.shape}")
    if y.size == 0 or np.any(g < 0):
        return float("nan")
    majority = np.bincount(y).argmax()
    gain = (p.argmax(axis=1) == y).astype(np.float64) - (y == majority)
    _, inverse = np.unique(g, return_inverse=True)
    per_group = np.bincount(inverse, weights=gain)
    per_group = per_group[per_group != 0]
    if per_group.size == 0:
        return 1.0
    signs = np.random.default_rng(seed).choice((-1.0, 1.0), size=(n_draws, per_group.size))
    flipped = signs @ per_group
    return float((1 + np.sum(flipped >= per_group.sum() - 1e-9)) / (1 + n_draws))


def plot_episode_prediction(probs: np.ndarray, true_bins: np.ndarray, path: str | Path, *, bin_size: int = 2,
                            costs: np.ndarray | None = None, title: str | None = None) -> tuple[Path, Path]:
    """Heat map of the predicted bin distribution over one episode's steps, with the true bin on top.

    Writes `path` with suffix .png and .pdf (atomically); returns both paths. Censored steps (bin -1) are
    left out of the true-bin line; steps with a cost are marked along the bottom.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..utils.io import atomic_write

    p = np.asarray(probs, dtype=np.float64)
    y = np.asarray(true_bins, dtype=np.int64)
    if p.ndim != 2 or y.shape != (p.shape[0],):
        raise ValueError(f"plot_episode_prediction: expected probs (T, n_bins) and true_bins (T,), "
                         f"got {p.shape} and {y.shape}")
    n_steps, n_bins = p.shape
    fig, ax = plt.subplots(figsize=(max(6.0, min(16.0, n_steps / 20)), 4.0))
    image = ax.imshow(p.T, origin="lower", aspect="auto", cmap="viridis", vmin=0.0, vmax=max(float(p.max()), 1e-6),
                      extent=(-0.5, n_steps - 0.5, -0.5, n_bins - 0.5), interpolation="nearest")
    steps = np.arange(n_steps)
    known = y >= 0
    ax.plot(steps[known], y[known], color="tab:red", lw=1.2, marker=".", ms=2, ls="-", label="true bin")
    ax.plot(steps, p.argmax(axis=1), color="white", lw=0.8, ls="--", label="predicted (argmax)")
    if costs is not None:
        c = np.asarray(costs).reshape(-1)
        hit = np.flatnonzero(c > 0)
        ax.scatter(hit, np.full(hit.shape, -0.3), marker="|", color="tab:orange", s=40, label="cost > 0")
    ax.set_xlabel("env step")
    ax.set_ylabel(f"steps-to-cost bin ({bin_size} steps each)")
    ax.set_xlim(-0.5, n_steps - 0.5)
    ax.set_ylim(-0.8, n_bins - 0.5)
    ax.set_title(title or "S2C predicted distribution along one episode")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3, fontsize=8, frameon=False)
    fig.colorbar(image, ax=ax, label="P(bin | state)")
    fig.tight_layout()
    stem = Path(path).with_suffix("")
    out = []
    for suffix in (".png", ".pdf"):
        target = stem.with_suffix(suffix)
        atomic_write(target, lambda tmp, s=suffix: fig.savefig(tmp, format=s[1:], dpi=150))
        out.append(target)
    plt.close(fig)
    return out[0], out[1]
