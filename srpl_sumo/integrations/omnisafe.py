"""This project's Gymnasium envs as OmniSafe 0.5.0 CMDPs, so OmniSafe's algorithms train on them directly.

    import srpl_sumo.integrations.omnisafe  # registers SRPLSumo-v0 and SRPLToyHazard-v0
    agent = omnisafe.Agent("PPOLag", "SRPLSumo-v0", custom_cfgs={
        "env_cfgs": {"scenarios": ["../shared/scenarios/womd_scenarionet"], "traffic": "reactive"}, ...})
    agent.learn()

`env_cfgs` are the env's own keyword arguments (`ScenarioDrivingEnv(**env_cfgs)`, `ToyHazardEnv(**env_cfgs)`).
Only PPOLag's yaml in OmniSafe 0.5.0 declares `env_cfgs`; OmniSafe refuses the key for every other
algorithm (`KeyError: 'Invalid key: env_cfgs'`), so for those give them beforehand with
`set_env_kwargs(SRPL_SUMO_ID, scenarios=[...], ...)` (env_cfgs, where accepted, override them).
One env per CMDP (OmniSafe's `vector_env_nums` must be 1: libsumo runs one simulation per process).
The CMDP returns the env's per-step `info["cost"]` as OmniSafe's cost, clips actions to the action box as
this project's trainer does, and ends episodes where the env does (its own horizon: no TimeLimit wrapper;
OmniSafe's AutoReset wrapper resets). The first reset after `set_seed` uses that seed; later resets
continue the env's generator.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from omnisafe.envs.core import CMDP, env_register

SRPL_SUMO_ID = "SRPLSumo-v0"
TOY_ID = "SRPLToyHazard-v0"

_ENV_KWARGS: dict[str, dict[str, Any]] = {}


def set_env_kwargs(env_id: str, **env_kwargs: Any) -> None:
    """Keyword arguments of the env behind `env_id` for CMDPs made from now on (in this process)."""
    if env_id not in (SRPL_SUMO_ID, TOY_ID):
        raise ValueError(f"set_env_kwargs: env_id: must be {SRPL_SUMO_ID!r} or {TOY_ID!r}, got {env_id!r}")
    _ENV_KWARGS[env_id] = dict(env_kwargs)


class GymnasiumCMDP(CMDP):
    """One Gymnasium env with a per-step `info["cost"]` behind OmniSafe's CMDP interface (torch tensors)."""

    need_auto_reset_wrapper = True
    need_time_limit_wrapper = False
    _num_envs = 1
    metadata: ClassVar[dict[str, Any]] = {}

    def __init__(self, env_id: str, num_envs: int = 1, device: str | torch.device = "cpu", **env_kwargs: Any) -> None:
        if num_envs != 1:
            raise ValueError(f"{env_id}: vector_env_nums: must be 1 (one env per process), got {num_envs}")
        self._env_id = env_id
        self._device = torch.device(device)
        self._env = self.make_env(**{**_ENV_KWARGS.get(env_id, {}), **env_kwargs})
        self._observation_space = self._env.observation_space
        self._action_space = self._env.action_space
        self._low = np.asarray(self._action_space.low, dtype=np.float32)
        self._high = np.asarray(self._action_space.high, dtype=np.float32)
        self._seed: int | None = None
        self.env_spec_log: dict[str, Any] = {}

    def make_env(self, **env_kwargs: Any) -> gym.Env:
        raise NotImplementedError

    def _tensor(self, x: Any, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=dtype, device=self._device)

    def step(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor,
                                                  torch.Tensor, dict[str, Any]]:
        act = np.clip(action.detach().cpu().numpy().astype(np.float32).reshape(self._low.shape), self._low, self._high)
        obs, reward, terminated, truncated, info = self._env.step(act)
        try:
            cost = float(info["cost"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{self._env_id}: info['cost'] missing or not a number") from None
        truncated = bool(truncated) and not bool(terminated)
        return (self._tensor(obs), self._tensor(float(reward)), self._tensor(cost),
                self._tensor(bool(terminated), torch.bool), self._tensor(truncated, torch.bool), {})

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[torch.Tensor,
                                                                                            dict[str, Any]]:
        if seed is None:
            seed, self._seed = self._seed, None
        obs, _ = self._env.reset(seed=seed, options=options)
        return self._tensor(obs), {}

    def set_seed(self, seed: int) -> None:
        self._seed = int(seed)

    @property
    def max_episode_steps(self) -> int | None:
        return None

    def spec_log(self, logger: Any) -> None:
        return None

    def render(self) -> Any:
        return self._env.render()

    def close(self) -> None:
        self._env.close()


@env_register
class SRPLSumoCMDP(GymnasiumCMDP):
    """The SUMO driving env (`srpl_sumo/ScenarioDriving-v0`) as OmniSafe's `SRPLSumo-v0`."""

    _support_envs: ClassVar[list[str]] = [SRPL_SUMO_ID]

    def make_env(self, **env_kwargs: Any) -> gym.Env:
        from srpl_sumo.env.driving_env import ScenarioDrivingEnv

        return ScenarioDrivingEnv(**env_kwargs)


@env_register
class ToyHazardCMDP(GymnasiumCMDP):
    """The toy hazard env of the learner tests (`srpl_sumo/ToyHazard-v0`) as OmniSafe's `SRPLToyHazard-v0`."""

    _support_envs: ClassVar[list[str]] = [TOY_ID]

    def make_env(self, **env_kwargs: Any) -> gym.Env:
        from srpl_sumo.algos.toy_env import ToyHazardEnv

        return ToyHazardEnv(**env_kwargs)
