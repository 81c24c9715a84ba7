"""FIFO ring buffer of labelled states: the S2C model learns from the recent history of episodes."""

from __future__ import annotations

import numpy as np
import torch


class LabelBuffer:
    """Fixed-capacity (state, bin) store; adding past capacity overwrites the oldest entries."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if capacity < 1 or obs_dim < 1:
            raise ValueError(f"LabelBuffer: capacity and obs_dim must be >= 1, got {capacity}, {obs_dim}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self._obs = np.zeros((self.capacity, self.obs_dim), dtype=np.float32)
        self._bins = np.zeros(self.capacity, dtype=np.int64)
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs: np.ndarray, bins: np.ndarray) -> None:
        obs = np.asarray(obs, dtype=np.float32)
        bins = np.asarray(bins, dtype=np.int64)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim or bins.shape != (obs.shape[0],):
            raise ValueError(f"LabelBuffer.add: expected obs (N, {self.obs_dim}) and bins (N,), "
                             f"got {obs.shape} and {bins.shape}")
        n = obs.shape[0]
        if n > self.capacity:
            obs, bins, n = obs[-self.capacity:], bins[-self.capacity:], self.capacity
        idx = (self._next + np.arange(n)) % self.capacity
        self._obs[idx] = obs
        self._bins[idx] = bins
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self._size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        if self._size == 0:
            raise ValueError("LabelBuffer.sample: buffer is empty")
        idx = rng.integers(0, self._size, size=batch_size)
        return self._obs[idx], self._bins[idx]

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """All stored (obs, bins), oldest first (copies)."""
        if self._size < self.capacity:
            return self._obs[:self._size].copy(), self._bins[:self._size].copy()
        order = (self._next + np.arange(self.capacity)) % self.capacity
        return self._obs[order], self._bins[order]

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Storage as laid out (not reordered), so a resumed run samples exactly what the original would."""
        return {"obs": torch.from_numpy(self._obs[:self._size].copy()),
                "bins": torch.from_numpy(self._bins[:self._size].copy()),
                "next": torch.tensor(self._next, dtype=torch.int64)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        obs = state["obs"].cpu().numpy()
        bins = state["bins"].cpu().numpy()
        nxt = int(state["next"])
        self._next = 0
        self._size = 0
        n = obs.shape[0]
        exact = obs.ndim == 2 and obs.shape[1] == self.obs_dim and bins.shape == (n,) \
            and (nxt == n <= self.capacity or (n == self.capacity and 0 <= nxt < n))
        if exact:
            self._obs[:n] = obs
            self._bins[:n] = bins
            self._size = n
            self._next = nxt % self.capacity
        else:  # another capacity: keep the newest entries, in age order
            order = (nxt + np.arange(n)) % max(n, 1)
            self.add(obs[order], bins[order])
