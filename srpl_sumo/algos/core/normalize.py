"""Running mean/std observation normaliser: scales differ across lidar, speed and waypoints.

OmniSafe 0.5.0's (`common/normalizer.py`, applied by its ObsNormalize wrapper with clip 5): every
observation is pushed before it is normalised; the std is the SAMPLE std (sum of squares / (n - 1)),
floored at 1e-2 so that a constant feature maps to 0 instead of blowing up; while at most one
observation has been seen the input passes through unchanged.
"""

from __future__ import annotations

import numpy as np
import torch


class RunningNormalizer:
    """Normalise by the running mean/std of every observation seen so far (Chan et al. parallel update), clip +-clip."""

    def __init__(self, dim: int, clip: float = 5.0, std_floor: float = 1e-2) -> None:
        self.dim = dim
        self.clip = clip
        self.std_floor = std_floor
        self.mean = np.zeros(dim, dtype=np.float64)
        self.sumsq = np.zeros(dim, dtype=np.float64)
        self.count = 0.0

    @property
    def var(self) -> np.ndarray:
        """Sample variance (n - 1 in the denominator), zeros before two observations."""
        return self.sumsq / (self.count - 1.0) if self.count > 1 else np.zeros(self.dim)

    @property
    def std(self) -> np.ndarray:
        return np.maximum(np.sqrt(self.var), self.std_floor)

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, dtype=np.float64).reshape(-1, self.dim)
        n = batch.shape[0]
        if n == 0:
            return
        if n == 1:  # one observation per rollout step: the same arithmetic without the reductions
            b_mean, b_sumsq = batch[0], 0.0
        else:
            b_mean = batch.mean(0)
            b_sumsq = np.square(batch - b_mean).sum(0)
        total = self.count + n
        delta = b_mean - self.mean
        self.sumsq = self.sumsq + b_sumsq + delta ** 2 * self.count * n / total
        self.mean = self.mean + delta * n / total
        self.count = total

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.count <= 1:
            return np.asarray(obs, dtype=np.float32)
        out = (np.asarray(obs, dtype=np.float64) - self.mean) / self.std
        return np.clip(out, -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"mean": torch.from_numpy(self.mean.copy()), "sumsq": torch.from_numpy(self.sumsq.copy()),
                "count": torch.tensor(self.count, dtype=torch.float64),
                "clip": torch.tensor(self.clip, dtype=torch.float64),
                "std_floor": torch.tensor(self.std_floor, dtype=torch.float64)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.mean = state["mean"].numpy().astype(np.float64).copy()
        self.count = float(state["count"])
        if "sumsq" in state:
            self.sumsq = state["sumsq"].numpy().astype(np.float64).copy()
        else:  # checkpoints before the OmniSafe normaliser stored the population variance
            self.sumsq = state["var"].numpy().astype(np.float64) * self.count
        self.clip = float(state["clip"])
        self.std_floor = float(state["std_floor"]) if "std_floor" in state else 1e-2
        self.dim = self.mean.shape[0]


class IdentityNormalizer(RunningNormalizer):
    """Same interface, no scaling (obs_normalize=False)."""

    def update(self, batch: np.ndarray) -> None:
        return None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float32)
