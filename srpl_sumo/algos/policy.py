"""Policy export: a checkpoint becomes an object that maps raw observations to actions (for evaluation)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .core.networks import GaussianActor
from .core.normalize import RunningNormalizer
from .core.rollout import Augmenter, policy_input
from .core.trainer import load_checkpoint


class Policy:
    """Actor + its observation normaliser (+ the S2C augmenter for SRPL agents), frozen, on CPU by default."""

    def __init__(self, actor: GaussianActor, normalizer: RunningNormalizer, augmenter: Augmenter | None,
                 act_low: np.ndarray, act_high: np.ndarray, config: dict[str, Any], device: str = "cpu",
                 seed: int = 0) -> None:
        self.actor = actor.eval()
        self.normalizer = normalizer
        self.augmenter = augmenter
        self.act_low, self.act_high = np.asarray(act_low, np.float32), np.asarray(act_high, np.float32)
        self.config = config
        self.device = torch.device(device)
        self.obs_dim = normalizer.dim
        self.act_dim = self.act_low.shape[0]
        self._rng = np.random.default_rng(seed)

    @property
    def label(self) -> str:
        from .registry import agent_label

        return agent_label(self.config["algo"], bool(self.config.get("srpl"))) if self.config else "policy"

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions (B, act_dim) in the action bounds for raw observations (B, obs_dim); mean action by default."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"Policy.act: obs must have shape (B, {self.obs_dim}), got {obs.shape}")
        dist = self.actor(policy_input(obs, self.normalizer, self.augmenter, self.device))
        act = dist.loc.cpu().numpy()
        if not deterministic:
            act = act + dist.scale.cpu().numpy() * self._rng.standard_normal(act.shape)
        act = np.clip(act, self.act_low, self.act_high).astype(np.float32)
        return act[0] if single else act


def load_policy(checkpoint: str | os.PathLike, augmenter: Augmenter | None = None, device: str = "cpu",
                seed: int = 0) -> Policy:
    """Load `final.pt` / `last.pt` (or a run directory holding them) into a Policy.

    SRPL checkpoints rebuild `srpl_sumo.srpl.SRPLAugmenter` from the stored S2CConfig unless `augmenter`
    (an object of the same shape) is given; its state is loaded either way.
    """
    path = Path(checkpoint)
    if path.is_dir():
        path = next((p for p in (path / "final.pt", path / "checkpoints" / "last.pt") if p.exists()), path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no checkpoint (expected a .pt file or a run dir with final.pt)")
    try:
        state = load_checkpoint(path)
        cfg = state["config"]
        obs_dim, act_dim, extra_dim = int(state["obs_dim"]), int(state["act_dim"]), int(state["extra_dim"])
        actor = GaussianActor(obs_dim + extra_dim, act_dim, tuple(cfg["hidden_sizes"]), cfg["activation"])
        actor.load_state_dict(state["learner"]["actor"])
    except (KeyError, RuntimeError, TypeError) as e:
        raise ValueError(f"{path}: checkpoint: not a srpl-sumo training checkpoint ({e})") from None
    normalizer = RunningNormalizer(obs_dim)
    normalizer.load_state_dict(state["normalizer"])
    if not cfg.get("obs_normalize", True):
        from .core.normalize import IdentityNormalizer
        normalizer = IdentityNormalizer(obs_dim)
    if state.get("augmenter") is not None:
        if augmenter is None:
            from srpl_sumo.srpl import S2CConfig, SRPLAugmenter

            s2c = dict(cfg["s2c"] or {})
            if "hidden" in s2c:
                s2c["hidden"] = tuple(s2c["hidden"])
            augmenter = SRPLAugmenter(obs_dim, S2CConfig(**s2c), seed=int(cfg["seed"]), device=device)
        augmenter.load_state_dict(state["augmenter"])
        if hasattr(augmenter, "attach_normalizer"):
            augmenter.attach_normalizer(normalizer)
        if augmenter.extra_dim != extra_dim:
            raise ValueError(f"{path}: augmenter: extra_dim {augmenter.extra_dim} != checkpoint's {extra_dim}")
    else:
        augmenter = None
    return Policy(actor.to(device), normalizer, augmenter, state["act_low"].numpy(), state["act_high"].numpy(), cfg,
                  device=device, seed=seed)
