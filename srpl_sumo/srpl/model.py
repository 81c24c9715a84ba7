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


def numpy_probs(weights: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray) -> np.ndarray:
    """Softmax output of the MLP given by `weights`; a few rows run ~3x faster than eager torch."""
    h = np.asarray(obs, dtype=np.float32)
    last = len(weights) - 1
    for i, (w_t, b) in enumerate(weights):
        h = h @ w_t
        h += b
        if i < last:
            np.maximum(h, 0.0, out=h)
    h -= h.max(axis=-1, keepdims=True)
    np.exp(h, out=h)
    h /= h.sum(axis=-1, keepdims=True)
    return h


class TargetProbs:
    """A frozen S2C model as a picklable numpy function raw (B, obs_dim) -> (B, n_bins), for rollout workers."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]]) -> None:
        self.weights = weights

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return numpy_probs(self.weights, obs)
