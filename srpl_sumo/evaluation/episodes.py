"""Run a policy over scenarios and collect one row of episode metrics per episode."""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Sequence

import numpy as np
import pandas as pd

EPISODE_COLUMNS = ("scenario_id", "reward", "cost", "route_completion", "success", "out_of_road", "crash_steps",
                   "length")


def evaluate_policy(policy: Any, scenarios: str | os.PathLike | Sequence[Any], traffic: str = "reactive",
                    episodes: int | None = None, noise_sigma: float = 0.0, seed: int = 0, config: Any = None,
                    cache_root: str | os.PathLike = "sumo_nets", progress: bool = True) -> pd.DataFrame:
    """Episodes of `policy` ("expert", "random", or an object with `act(obs (B, D), deterministic) -> (B, 2)`).

    Scenarios are taken in order (`episodes=None`: each once; more episodes cycle through them).
    "expert" replays the logged ego through the same env (`ego_control="log_replay"`); "random"
    draws uniform actions from a generator seeded with `seed`. Lidar noise of `noise_sigma` is added
    by `LidarNoise`. Columns: `EPISODE_COLUMNS` plus episode, scenario_index, outcome (the episode's one
    outcome), traffic, rules, noise_sigma, seed, simulation_error.
    """
    from tqdm import tqdm

    from ..env.driving_env import DrivingConfig, ScenarioDrivingEnv
    from ..env.wrappers import LidarNoise

    config = config or DrivingConfig()
    if isinstance(policy, str):
        if policy not in ("expert", "random"):
            raise ValueError(f"policy: must be 'expert', 'random' or a policy object, got {policy!r}")
        if policy == "expert":
            config = dataclasses.replace(config, ego_control="log_replay")
    kwargs: dict[str, Any] = dict(traffic=traffic, sampling="sequential", config=config, cache_root=cache_root)
    items = [scenarios] if isinstance(scenarios, (str, os.PathLike)) else list(scenarios)
    from ..scenario.model import Scenario

    if items and all(isinstance(s, Scenario) for s in items):
        kwargs["scenario_objects"] = items
    else:
        kwargs["scenarios"] = items
    base = ScenarioDrivingEnv(**kwargs)
    env = LidarNoise(base, noise_sigma, base.config.lidar.num_beams) if noise_sigma > 0 else base
    n = base.num_scenarios if episodes is None else int(episodes)
    rng = np.random.default_rng(seed)
    rows = []
    try:
        for k in tqdm(range(n), desc=f"evaluate {policy if isinstance(policy, str) else 'policy'}",
                      disable=not progress, unit="ep"):
            index = k % base.num_scenarios
            try:
                obs, info = env.reset(seed=seed + k, options={"scenario_index": index})
            except (RuntimeError, ValueError, OSError) as e:
                rows.append({"episode": k, "scenario_index": index, "scenario_id": "", "simulation_error": str(e)})
                continue
            done = False
            mode = policy if isinstance(policy, str) else None
            while not done:
                if mode == "random":
                    action = rng.uniform(-1.0, 1.0, 2)
                elif mode == "expert":
                    action = np.zeros(2)
                else:
                    action = np.asarray(policy.act(obs[None, :], deterministic=True)).reshape(-1)[:2]
                obs, reward, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            ep = info["episode"]
            rows.append({**{c: ep[c] for c in EPISODE_COLUMNS}, "episode": k, "scenario_index": index,
                         "outcome": ep.get("outcome", ""), "simulation_error": info.get("simulation_error", "")})
    finally:
        env.close()
    df = pd.DataFrame(rows)
    for c in EPISODE_COLUMNS:
        if c not in df:
            df[c] = np.nan
    df["traffic"] = traffic
    df["rules"] = base.config.rules
    df["noise_sigma"] = float(noise_sigma)
    df["seed"] = int(seed)
    lead = list(EPISODE_COLUMNS)
    return df[lead + [c for c in df.columns if c not in lead]]
