"""Stores of labelled states for the S2C model: the run's whole history (per-bin reservoirs) or a FIFO window."""

from __future__ import annotations

import json

import numpy as np
import torch

from .config import BIN_WEIGHTS


def _labelled_batch(owner: str, obs: np.ndarray, bins: np.ndarray, obs_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """States (N, obs_dim) float32 and their bins (N,) int64, or a one-line error naming the buffer."""
    obs = np.asarray(obs, dtype=np.float32)
    bins = np.asarray(bins, dtype=np.int64)
    if obs.ndim != 2 or obs.shape[1] != obs_dim or bins.shape != (obs.shape[0],):
        raise ValueError(f"{owner}.add: expected obs (N, {obs_dim}) and bins (N,), got {obs.shape} and {bins.shape}")
    return obs, bins


class LabelBuffer:
    """Fixed-capacity (state, bin) store; adding past capacity overwrites the oldest entries. Each state can carry
    a group id (the held-out buffer's episode number, for tests paired by episode; -1 = none)."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if capacity < 1 or obs_dim < 1:
            raise ValueError(f"LabelBuffer: capacity and obs_dim must be >= 1, got {capacity}, {obs_dim}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self._obs = np.zeros((self.capacity, self.obs_dim), dtype=np.float32)
        self._bins = np.zeros(self.capacity, dtype=np.int64)
        self._groups = np.full(self.capacity, -1, dtype=np.int64)
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs: np.ndarray, bins: np.ndarray, groups: int | np.ndarray = -1) -> None:
        obs, bins = _labelled_batch("LabelBuffer", obs, bins, self.obs_dim)
        n = obs.shape[0]
        groups = np.broadcast_to(np.asarray(groups, dtype=np.int64), (n,))
        if n > self.capacity:
            obs, bins, groups, n = obs[-self.capacity:], bins[-self.capacity:], groups[-self.capacity:], self.capacity
        idx = (self._next + np.arange(n)) % self.capacity
        self._obs[idx] = obs
        self._bins[idx] = bins
        self._groups[idx] = groups
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self._size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        if self._size == 0:
            raise ValueError("LabelBuffer.sample: buffer is empty")
        idx = rng.integers(0, self._size, size=batch_size)
        return self._obs[idx], self._bins[idx]

    def _order(self) -> np.ndarray:
        if self._size < self.capacity:
            return np.arange(self._size)
        return (self._next + np.arange(self.capacity)) % self.capacity

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """All stored (obs, bins), oldest first (copies)."""
        order = self._order()
        return self._obs[order], self._bins[order]

    def groups(self) -> np.ndarray:
        """The stored states' group ids, in the order of `arrays()`."""
        return self._groups[self._order()]

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Storage as laid out (not reordered), so a resumed run samples exactly what the original would."""
        return {"obs": torch.from_numpy(self._obs[:self._size].copy()),
                "bins": torch.from_numpy(self._bins[:self._size].copy()),
                "groups": torch.from_numpy(self._groups[:self._size].copy()),
                "next": torch.tensor(self._next, dtype=torch.int64)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        obs = state["obs"].cpu().numpy()
        bins = state["bins"].cpu().numpy()
        groups = state["groups"].cpu().numpy() if "groups" in state else np.full(bins.shape, -1, np.int64)
        nxt = int(state["next"])
        self._next = 0
        self._size = 0
        n = obs.shape[0]
        exact = obs.ndim == 2 and obs.shape[1] == self.obs_dim and bins.shape == (n,) \
            and (nxt == n <= self.capacity or (n == self.capacity and 0 <= nxt < n))
        if exact:
            self._obs[:n] = obs
            self._bins[:n] = bins
            self._groups[:n] = groups
            self._size = n
            self._next = nxt % self.capacity
        else:  # another capacity: keep the newest entries, in age order
            order = (nxt + np.arange(n)) % max(n, 1)
            self.add(obs[order], bins[order], groups[order])


class HistoryBuffer:
    """The run's safety history in bounded memory: one reservoir of float16 states per steps-to-cost bin.

    Every state labelled with bin b enters b's reservoir (Vitter's algorithm R): while a bin has seen at most
    `bin_capacity` states it keeps all of them, after that a uniform sample of all it has seen, old and new
    alike. Near-violation bins are rare, so they keep (nearly) everything; the far bin, which dominates once the
    policy is safe, is thinned. `sample` draws a bin with probability seen_b / seen (the label frequencies of
    the whole history), then a state uniformly inside it: in expectation the minibatches of a buffer that kept
    every state. With `bin_weights="recent"` it draws bins by `recent` instead, label counts in which a state k
    states old weighs exp(-k / recent_window): the label mix of the newest states, the states still from the
    whole history.
    Storage grows on demand up to n_bins * bin_capacity * obs_dim * 2 bytes.
    """

    def __init__(self, bin_capacity: int, obs_dim: int, n_bins: int, seed: int = 0,
                 bin_weights: str = "history", recent_window: int = 100_000) -> None:
        if bin_capacity < 1 or obs_dim < 1 or n_bins < 1:
            raise ValueError(f"HistoryBuffer: bin_capacity, obs_dim and n_bins must be >= 1, got {bin_capacity}, "
                             f"{obs_dim}, {n_bins}")
        if bin_weights not in BIN_WEIGHTS or recent_window < 1:
            raise ValueError(f"HistoryBuffer: bin_weights must be one of {BIN_WEIGHTS} and recent_window >= 1, got "
                             f"{bin_weights!r}, {recent_window}")
        self.bin_capacity, self.obs_dim, self.n_bins = int(bin_capacity), int(obs_dim), int(n_bins)
        self.draw, self.recent_window = bin_weights, int(recent_window)
        self._obs = [np.zeros((0, self.obs_dim), dtype=np.float16) for _ in range(self.n_bins)]
        self._stored = np.zeros(self.n_bins, dtype=np.int64)
        self.seen = np.zeros(self.n_bins, dtype=np.int64)
        """States ever labelled with each bin (stored or not)."""
        self.recent = np.zeros(self.n_bins, dtype=np.float64)
        """Label counts decayed by exp(-1 / recent_window) per later state (kept whatever `bin_weights` is)."""
        self._rng = np.random.default_rng([int(seed), 0x5EE])

    def __len__(self) -> int:
        return int(self._stored.sum())

    @property
    def nbytes(self) -> int:
        """Bytes held by the state arrays (allocated, including room to grow)."""
        return int(sum(a.nbytes for a in self._obs))

    def _room(self, b: int, size: int) -> None:
        have = self._obs[b]
        if have.shape[0] >= size:
            return
        grown = np.zeros((min(self.bin_capacity, max(size, 2 * have.shape[0], 256)), self.obs_dim), np.float16)
        grown[:self._stored[b]] = have[:self._stored[b]]
        self._obs[b] = grown

    def add(self, obs: np.ndarray, bins: np.ndarray) -> None:
        obs, bins = _labelled_batch("HistoryBuffer", obs, bins, self.obs_dim)
        if bins.size and (bins.min() < 0 or bins.max() >= self.n_bins):
            raise ValueError(f"HistoryBuffer.add: bins must lie in [0, {self.n_bins}), got {bins.min()}..{bins.max()}")
        cap = self.bin_capacity
        age = np.arange(bins.size - 1, -1, -1, dtype=np.float64)  # the last state of the batch is the newest
        self.recent = self.recent * np.exp(-bins.size / self.recent_window) \
            + np.bincount(bins, weights=np.exp(-age / self.recent_window), minlength=self.n_bins)
        for b in np.unique(bins):
            rows = obs[bins == b]
            k = self.seen[b] + np.arange(rows.shape[0])  # index of each state among all of bin b's
            slot = np.where(k < cap, k, -1)
            over = k >= cap
            if over.any():  # algorithm R: the k-th state replaces a random slot with probability cap / (k + 1)
                r = self._rng.integers(0, k[over] + 1)
                slot[over] = np.where(r < cap, r, -1)
            self._room(b, int(min(cap, self.seen[b] + rows.shape[0])))
            keep = slot >= 0
            self._obs[b][slot[keep]] = rows[keep]  # repeated slots: the later state wins, as in the sequential form
            self.seen[b] += rows.shape[0]
            self._stored[b] = min(cap, self.seen[b])

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(obs float32 (B, obs_dim), bins (B,)): bins drawn by `bin_weights()`, states uniformly within."""
        if self.seen.sum() == 0:
            raise ValueError("HistoryBuffer.sample: buffer is empty")
        bins = rng.choice(self.n_bins, size=batch_size, p=self.bin_weights())
        pos = np.floor(rng.random(batch_size) * self._stored[bins]).astype(np.int64)
        obs = np.empty((batch_size, self.obs_dim), dtype=np.float32)
        for b in np.unique(bins):
            sel = bins == b
            obs[sel] = self._obs[b][pos[sel]]
        return obs, bins.astype(np.int64)

    def bin_weights(self) -> np.ndarray:
        """Probability of drawing each bin: seen_b / seen ("history") or the decayed `recent` counts ("recent").
        A bin with weight > 0 has seen a state, so it stores one."""
        w = self.seen.astype(np.float64) if self.draw == "history" else self.recent
        return w / w.sum()

    def state_dict(self) -> dict:
        """Stored states per bin (float16), seen and recent counts and the reservoir generator: resumes exactly."""
        return {"kind": "history", "obs": [torch.from_numpy(self._obs[b][:self._stored[b]].copy())
                                           for b in range(self.n_bins)],
                "seen": torch.from_numpy(self.seen.copy()), "recent": torch.from_numpy(self.recent.copy()),
                "rng": json.dumps(self._rng.bit_generator.state)}

    def load_state_dict(self, state: dict) -> None:
        if state.get("kind") != "history" or len(state["obs"]) != self.n_bins:
            raise ValueError(f"HistoryBuffer.load_state_dict: expected a history buffer of {self.n_bins} bins")
        self.seen = state["seen"].cpu().numpy().astype(np.int64).copy()
        # states saved before the recent counts existed: the whole history's counts are the best estimate there is
        recent = state.get("recent")
        self.recent = self.seen.astype(np.float64) if recent is None else recent.cpu().numpy().astype(np.float64)
        for b, t in enumerate(state["obs"]):
            rows = t.cpu().numpy().astype(np.float16)[:self.bin_capacity]
            if rows.ndim != 2 or rows.shape[1] != self.obs_dim:
                raise ValueError(f"HistoryBuffer.load_state_dict: bin {b} holds shape {tuple(rows.shape)}")
            self._obs[b] = rows.copy() if rows.shape[0] else np.zeros((0, self.obs_dim), np.float16)
            self._stored[b] = rows.shape[0]
        self._rng.bit_generator.state = json.loads(state["rng"])
