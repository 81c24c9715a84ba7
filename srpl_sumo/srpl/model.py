"""The S2C classifier: state -> distribution over binned steps-to-cost."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


class S2CModel(nn.Module):
    """MLP with ReLU hidden layers and a softmax over the steps-to-cost bins, trained by NLL."""

    def __init__(self, obs_dim: int, n_bins: int, hidden: Sequence[int] = (256, 256, 128)) -> None:
        super().__init__()
        if obs_dim < 1 or n_bins < 1:
            raise ValueError(f"S2CModel: obs_dim and n_bins must be >= 1, got {obs_dim}, {n_bins}")
        self.obs_dim = int(obs_dim)
        self.n_bins = int(n_bins)
        widths = [self.obs_dim, *(int(h) for h in hidden)]
        layers: list[nn.Module] = []
        for w_in, w_out in pairwise(widths):
            layers += [nn.Linear(w_in, w_out), nn.ReLU()]
        layers.append(nn.Linear(widths[-1], self.n_bins))
        self.net = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits over the bins, shape (..., n_bins)."""
        return self.net(obs)

    def probs(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net(obs), dim=-1)

    def nll_loss(self, obs: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
        """The study's Eq. (1): -E[log S(y | s)] over a minibatch."""
        return F.cross_entropy(self.net(obs), bins)

    def numpy_weights(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(W^T, b) per linear layer as contiguous float32 arrays, for the single-observation fast path."""
        return [(m.weight.detach().cpu().numpy().T.astype(np.float32, copy=True),
                 m.bias.detach().cpu().numpy().astype(np.float32, copy=True))
                for m in self.net if isinstance(m, nn.Linear)]


LOG_P_FLOOR = -10.0
"""log-probabilities below this are clipped before scaling (p < 4.5e-5 carries no further information)."""


def scale_log_probs(log_p: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """The "log" p input: clip(log p, -10, 0) / 5 + 1 maps p = 1 -> 1, p = e^-5 -> 0, p <= e^-10 -> -1."""
    return log_p.clip(LOG_P_FLOOR, 0.0) / (-LOG_P_FLOOR / 2) + 1.0


def numpy_probs(weights: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray, log: bool = False) -> np.ndarray:
    """Softmax (or, with `log`, log-softmax) output of the MLP given by `weights`; a few rows run ~3x faster than
    eager torch."""
    h = np.asarray(obs, dtype=np.float32)
    last = len(weights) - 1
    for i, (w_t, b) in enumerate(weights):
        h = h @ w_t
        h += b
        if i < last:
            np.maximum(h, 0.0, out=h)
    h -= h.max(axis=-1, keepdims=True)
    if log:
        h -= np.log(np.exp(h).sum(axis=-1, keepdims=True))
        return h
    np.exp(h, out=h)
    h /= h.sum(axis=-1, keepdims=True)
    return h


def numpy_features(weights: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray, p_input: str) -> np.ndarray:
    """What the policy gets from the S2C model for `obs`: p ("raw") or the scaled log-probabilities ("log")."""
    if p_input == "log":
        return scale_log_probs(numpy_probs(weights, obs, log=True)).astype(np.float32, copy=False)
    return numpy_probs(weights, obs)


class TargetProbs:
    """A frozen S2C target as a picklable numpy function (B, obs_dim) -> (B, n_bins) of policy features, for the
    rollout workers. `reads_normalized`: feed it the normalised observation (the policy's), else the raw one."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], p_input: str = "raw",
                 reads_normalized: bool = False) -> None:
        self.weights = weights
        self.p_input = p_input
        self.reads_normalized = reads_normalized

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return numpy_features(self.weights, obs, self.p_input)
