"""Experience collection over a Gymnasium vector env: actions, info["cost"], episode tracking, Jc, SRPL feed."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch

from .buffer import RolloutBuffer
from .learner import Learner
from .networks import NumpyMLP
from .normalize import RunningNormalizer


class Augmenter(Protocol):
    """The SRPL hook (srpl_sumo.srpl.SRPLAugmenter implements it)."""

    extra_dim: int

    def augment(self, obs: torch.Tensor) -> torch.Tensor: ...

    def add_episode(self, raw_obs: np.ndarray, costs: np.ndarray, truncated: bool) -> None: ...

    def update(self) -> dict[str, float]: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


def policy_input(raw_obs: np.ndarray, normalizer: RunningNormalizer, augmenter: Augmenter | None,
                 device: str | torch.device) -> torch.Tensor:
    """What actor and critics see: normalise(raw), then with SRPL [normalise(raw), S2C_target(raw)].

    The S2C model sees the RAW observation (the env's is already in [0, 1]); its output is detached.
    """
    norm = torch.as_tensor(normalizer(raw_obs), dtype=torch.float32, device=device)
    if augmenter is None:
        return norm
    raw = torch.as_tensor(np.asarray(raw_obs, dtype=np.float32), device=device)
    with torch.no_grad():
        p = augmenter.augment(raw)[..., raw.shape[-1]:]
    return torch.cat([norm, p.detach().to(norm.device, torch.float32)], -1)


@dataclass
class EpochStats:
    """Completed-episode statistics of one collection round."""

    returns: list[float] = field(default_factory=list)
    costs: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    env_metrics: dict[str, list[float]] = field(default_factory=dict)

    def summary(self) -> dict[str, float]:
        out = {"charts/episodes": float(len(self.returns))}
        if self.returns:
            out["charts/episode_return"] = float(np.mean(self.returns))
            out["costs/episode_cost"] = float(np.mean(self.costs))
            out["charts/episode_length"] = float(np.mean(self.lengths))
        for key, vals in sorted(self.env_metrics.items()):
            if key not in ("reward", "cost", "length") and vals:
                out[f"charts/episode_{key}"] = float(np.mean(vals))
        return out


def _masked(info: dict, key: str, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    if key not in info:
        return None
    mask = np.asarray(info.get(f"_{key}", np.ones(n, dtype=bool)), dtype=bool)
    return np.asarray(info[key]), mask


def step_costs(infos: dict, done: np.ndarray, env_id: str) -> np.ndarray:
    """Per-env cost of this step; for envs that just ended it sits in final_info (same-step autoreset)."""
    n = done.shape[0]
    cost = np.zeros(n, dtype=np.float64)
    have = np.zeros(n, dtype=bool)
    live = _masked(infos, "cost", n)
    if live is not None:
        vals, mask = live
        mask = mask & ~done
        cost[mask] = vals[mask]
        have |= mask
    if done.any():
        final = _masked(infos.get("final_info", {}), "cost", n)
        if final is not None:
            vals, mask = final
            mask = mask & done
            cost[mask] = vals[mask]
            have |= mask
    if not have.all():
        raise ValueError(f"{env_id}: info['cost'] missing for env(s) {np.flatnonzero(~have).tolist()}: "
                         "constrained learners need a per-step cost in info")
    return cost


def _episode_metrics(infos: dict, i: int) -> dict[str, float]:
    final = infos.get("final_info", {})
    ep = final.get("episode")
    if not isinstance(ep, dict) or not np.asarray(final.get("_episode", np.ones(i + 1, bool)))[i]:
        return {}
    out = {}
    for key, vals in ep.items():
        if key.startswith("_"):
            continue
        try:
            mask = ep.get(f"_{key}")
            if mask is not None and not np.asarray(mask)[i]:
                continue
            out[key] = float(np.asarray(vals)[i])
        except (TypeError, ValueError, IndexError):
            continue
    return out


class RolloutPolicy:
    """The learner's actor and critics frozen in numpy for one epoch of collection (they change only in the
    update). Actions are mean + std * noise, the epoch's noise drawn at once from torch's global RNG (which
    the checkpoint saves); the cost critic is skipped for unconstrained learners (its values are never used)."""

    def __init__(self, learner: Learner) -> None:
        self.mean = NumpyMLP(learner.actor.mean)
        self.in_dim = self.mean.layers[0][0].shape[0]
        log_std = learner.actor.log_std.detach().cpu().numpy()
        self.std = np.exp(log_std).astype(np.float32)
        self._logp_const = float(-(log_std.astype(np.float64) + 0.5 * math.log(2.0 * math.pi)).sum())
        self.reward_value = NumpyMLP(learner.reward_critic.net)
        self.cost_value = NumpyMLP(learner.cost_critic.net) if learner.uses_cost else None

    def sample(self, inp: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Actions (B, act_dim) float32, unclipped, from standard-normal `noise` (B, act_dim), and their joint
        log-probabilities (B,)."""
        mean = self.mean(inp)
        act = mean + self.std * noise
        logp = self._logp_const - 0.5 * np.square(noise, dtype=np.float64).sum(-1)
        return act, logp

    def values(self, inp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v_r = self.reward_value(inp)[:, 0].astype(np.float64)
        v_c = self.cost_value(inp)[:, 0].astype(np.float64) if self.cost_value is not None else np.zeros_like(v_r)
        return v_r, v_c


class Collector:
    """Steps `envs` with the learner's actor; keeps each env's running episode (and raw observations for SRPL)."""

    def __init__(self, envs: gym.vector.VectorEnv, learner: Learner, normalizer: RunningNormalizer,
                 augmenter: Augmenter | None, env_id: str, jc_window: int, device: str | torch.device,
                 gamma: float = 0.99, lam: float = 0.95, lam_c: float = 0.95) -> None:
        if envs.metadata.get("autoreset_mode") not in (gym.vector.AutoresetMode.SAME_STEP, "SameStep"):
            raise ValueError(f"{env_id}: the vector env must use autoreset_mode=SAME_STEP (final obs/info in "
                             f"info['final_obs'/'final_info']), got {envs.metadata.get('autoreset_mode')!r}")
        self.envs, self.learner, self.normalizer, self.augmenter = envs, learner, normalizer, augmenter
        self.env_id = env_id
        self.gamma, self.lam, self.lam_c = gamma, lam, lam_c
        self.device = torch.device(device)
        self.n = envs.num_envs
        space = envs.single_action_space
        self.act_low = np.asarray(space.low, dtype=np.float32)
        self.act_high = np.asarray(space.high, dtype=np.float32)
        self.recent_costs: deque[float] = deque(maxlen=jc_window)
        self.obs: np.ndarray | None = None

    @property
    def jc(self) -> float:
        """Mean cost of the last `jc_window` completed episodes (0 before any completes)."""
        return float(np.mean(self.recent_costs)) if self.recent_costs else 0.0

    def reset(self, seed: int) -> None:
        obs, _ = self.envs.reset(seed=seed)
        self.obs = np.asarray(obs, dtype=np.float32)
        self._ret = np.zeros(self.n)
        self._cost = np.zeros(self.n)
        self._len = np.zeros(self.n, dtype=np.int64)
        self._raw: list[list[np.ndarray]] = [[] for _ in range(self.n)]
        self._costs: list[list[float]] = [[] for _ in range(self.n)]

    def policy_inputs(self, raw_obs: np.ndarray) -> np.ndarray:
        """`policy_input` in numpy (float32): the rollout's hot path, no tensors except the augmenter's call."""
        norm = self.normalizer(raw_obs)
        if self.augmenter is None:
            return norm
        raw = torch.from_numpy(np.ascontiguousarray(raw_obs, dtype=np.float32))
        with torch.no_grad():
            p = self.augmenter.augment(raw)[..., raw.shape[-1]:]
        return np.concatenate([norm, p.detach().cpu().numpy().astype(np.float32, copy=False)], -1)

    def collect(self, steps_per_env: int) -> tuple[RolloutBuffer, EpochStats]:
        if self.obs is None:
            raise RuntimeError("Collector.reset(seed) must come before collect()")
        policy = RolloutPolicy(self.learner)
        buf = RolloutBuffer(steps_per_env, self.n, policy.in_dim, self.act_low.shape[0])
        stats = EpochStats()
        noise = torch.randn((steps_per_env, self.n, self.act_low.shape[0]), dtype=torch.float32).numpy()
        for t in range(steps_per_env):
            raw = self.obs
            self.normalizer.update(raw)
            inp = self.policy_inputs(raw)
            act, logp = policy.sample(inp, noise[t])
            v_r, v_c = policy.values(inp)
            next_obs, reward, terminated, truncated, infos = self.envs.step(np.clip(act, self.act_low, self.act_high))
            terminated = np.asarray(terminated, dtype=bool)
            truncated = np.asarray(truncated, dtype=bool) & ~terminated
            done = terminated | truncated
            reward = np.asarray(reward, dtype=np.float64)
            cost = step_costs(infos, done, self.env_id)
            final_v_r = np.zeros(self.n)
            final_v_c = np.zeros(self.n)
            if truncated.any():
                idx = np.flatnonzero(truncated)
                final_obs = np.stack([np.asarray(infos["final_obs"][i], dtype=np.float32) for i in idx])
                final_v_r[idx], final_v_c[idx] = policy.values(self.policy_inputs(final_obs))
            buf.add(inp, act, logp, reward, cost, v_r, v_c, terminated, truncated, final_v_r, final_v_c)
            self._track(raw, reward, cost, done, truncated, infos, stats)
            self.obs = np.asarray(next_obs, dtype=np.float32)
        last_r, last_c = policy.values(self.policy_inputs(self.obs))
        buf.finish(last_r, last_c, self.gamma, self.lam, self.lam_c)
        return buf, stats

    def _track(self, raw: np.ndarray, reward: np.ndarray, cost: np.ndarray, done: np.ndarray,
               truncated: np.ndarray, infos: dict[str, Any], stats: EpochStats) -> None:
        self._ret += reward
        self._cost += cost
        self._len += 1
        if self.augmenter is not None:
            for i in range(self.n):
                self._raw[i].append(raw[i].copy())
                self._costs[i].append(float(cost[i]))
        for i in np.flatnonzero(done):
            stats.returns.append(float(self._ret[i]))
            stats.costs.append(float(self._cost[i]))
            stats.lengths.append(int(self._len[i]))
            for key, val in _episode_metrics(infos, i).items():
                stats.env_metrics.setdefault(key, []).append(val)
            self.recent_costs.append(float(self._cost[i]))
            if self.augmenter is not None:
                self.augmenter.add_episode(np.stack(self._raw[i]), np.asarray(self._costs[i]), bool(truncated[i]))
                self._raw[i], self._costs[i] = [], []
            self._ret[i] = self._cost[i] = 0.0
            self._len[i] = 0
