"""Running mean/std observation normaliser: scales differ across lidar, speed and waypoints."""

from __future__ import annotations

import numpy as np
import torch


class RunningNormalizer:
    """Normalise by the running mean/std of every observation seen so far (Chan et al. parallel update), clip +-clip."""

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-8) -> None:
        self.dim = dim
        self.clip = clip
        self.eps = eps
        self.mean = np.zeros(dim, dtype=np.float64)
        self.var = np.ones(dim, dtype=np.float64)
        self.count = 0.0

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, dtype=np.float64).reshape(-1, self.dim)
        n = batch.shape[0]
        if n == 0:
            return
        if n == 1:  # one observation per rollout step: the same arithmetic without the reductions
            b_mean, b_var = batch[0], 0.0
        else:
            b_mean = batch.mean(0)
            b_var = batch.var(0)
        total = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta ** 2 * self.count * n / total
        self.mean = self.mean + delta * n / total
        self.var = m2 / total
        self.count = total

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        out = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.eps)
        return np.clip(out, -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"mean": torch.from_numpy(self.mean.copy()), "var": torch.from_numpy(self.var.copy()),
                "count": torch.tensor(self.count, dtype=torch.float64),
                "clip": torch.tensor(self.clip, dtype=torch.float64)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.mean = state["mean"].numpy().astype(np.float64).copy()
        self.var = state["var"].numpy().astype(np.float64).copy()
        self.count = float(state["count"])
        self.clip = float(state["clip"])
        self.dim = self.mean.shape[0]


class IdentityNormalizer(RunningNormalizer):
    """Same interface, no scaling (obs_normalize=False)."""

    def update(self, batch: np.ndarray) -> None:
        return None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float32)
