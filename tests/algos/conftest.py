"""A tiny stand-in for srpl_sumo.srpl.SRPLAugmenter: implements the hook's protocol to test the wiring."""

from __future__ import annotations

import numpy as np
import pytest
import torch


class StandInAugmenter:
    """p = softmax(W raw_obs) over `extra_dim` bins; `update()` nudges W so that it visibly trains."""

    def __init__(self, obs_dim: int, extra_dim: int = 4, seed: int = 0) -> None:
        torch.manual_seed(seed)
        self.extra_dim = extra_dim
        self.model = torch.nn.Linear(obs_dim, extra_dim)
        self.episodes: list[tuple[np.ndarray, np.ndarray, bool]] = []
        self.events: list[str] = []
        self.updates = 0

    def augment(self, obs: torch.Tensor) -> torch.Tensor:
        p = torch.softmax(self.model(obs), -1).detach()
        return torch.cat([obs, p], -1)

    def add_episode(self, raw_obs: np.ndarray, costs: np.ndarray, truncated: bool) -> None:
        self.episodes.append((raw_obs, costs, truncated))
        self.events.append("add_episode")

    def update(self) -> dict[str, float]:
        with torch.no_grad():
            self.model.bias.add_(0.01)
        self.updates += 1
        self.events.append("s2c_update")
        return {"loss": 1.0 / self.updates, "episodes": float(len(self.episodes))}

    def state_dict(self) -> dict:
        return {"model": self.model.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.updates = int(state["updates"])


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks run fastest on one thread, and other tests share the two cores."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)


@pytest.fixture
def standin_augmenter():
    """The StandInAugmenter class (fixtures avoid importing from a tests package)."""
    return StandInAugmenter
