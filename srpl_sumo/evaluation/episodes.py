"""Run a policy over scenarios and collect one row of episode metrics per episode."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

EPISODE_COLUMNS = ("scenario_id", "reward", "cost", "route_completion", "success", "out_of_road", "crash_steps",
                   "length")


def evaluate_policy(policy: Any, scenarios: str | os.PathLike | Sequence[Any], traffic: str = "reactive",
                    episodes: int | None = None, noise_sigma: float = 0.0, seed: int = 0, config: Any = None,
                    cache_root: str | os.PathLike = "sumo_nets", progress: bool = True,
                    video_dir: str | os.PathLike | None = None, video_episodes: int | None = 3,
                    video_format: str | None = None) -> pd.DataFrame:
    """Episodes of `policy` ("expert", "random", or an object with `act(obs (B, D), deterministic) -> (B, 2)`).

    Scenarios are taken in order (`episodes=None`: each once; more episodes cycle through them).
    "expert" replays the logged ego through the same env (`ego_control="log_replay"`); "random"
    draws uniform actions from a generator seeded with `seed`. Lidar noise of `noise_sigma` is added
    by `LidarNoise`. Columns: `EPISODE_COLUMNS` plus episode, scenario_index, outcome (the episode's one
    outcome), traffic, rules, noise_sigma, seed, simulation_error; with `video_dir`, the first
    `video_episodes` episodes (None: all) are also written as videos there (`evaluation.video`, with the S2C
    distribution in the frames of SRPL agents) and their file names are in a `video` column.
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
    if video_dir is not None:
        kwargs["render_mode"] = "rgb_array"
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
            record = video_dir is not None and (video_episodes is None or k < int(video_episodes))
            info, frames = _run_episode(env, base, policy, rng, obs, record)
            ep = info["episode_summary"]
            row = {**{c: ep[c] for c in EPISODE_COLUMNS}, "episode": k, "scenario_index": index,
                   "outcome": ep.get("outcome", ""), "simulation_error": info.get("simulation_error", "")}
            if record:
                from .video import episode_outcome, safe_name, write_video

                outcome = episode_outcome(ep, row["simulation_error"])
                stem = Path(video_dir) / f"{safe_name(ep['scenario_id'])}_ep{k:03d}_{outcome}"
                row["video"] = write_video(frames, stem, fps=base.metadata["render_fps"], fmt=video_format).name
            rows.append(row)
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


def _run_episode(env: Any, base: Any, policy: Any, rng: np.random.Generator, obs: np.ndarray,
                 record: bool) -> tuple[dict, list[np.ndarray]]:
    """Step one episode to its end; with `record`, a frame after the reset and after every step."""
    s2c = _s2c_hook(policy) if record else None
    frames: list[np.ndarray] = []
    done, info = False, {}
    while True:
        if record:
            if s2c is not None:
                base.render_extras["s2c"] = s2c(obs)
            frames.append(base.render())
        if done:
            return info, frames
        obs, reward, terminated, truncated, info = env.step(policy_action(policy, obs, rng))
        done = terminated or truncated


def _s2c_hook(policy: Any):
    """For an SRPL agent, obs (D,) -> its S2C distribution (the frame's overlay); None for other policies."""
    augmenter = getattr(policy, "augmenter", None)
    if augmenter is None or not hasattr(augmenter, "probs"):
        return None
    import torch

    def probs(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            p = augmenter.probs(torch.as_tensor(np.asarray(obs, dtype=np.float32)[None]))
        return p.detach().cpu().numpy().reshape(-1)

    return probs


def policy_action(policy: Any, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The evaluated action for one observation: "random" draws uniformly, "expert" sends zeros (the env replays
    the log), a policy acts deterministically."""
    if isinstance(policy, str):
        return rng.uniform(-1.0, 1.0, 2) if policy == "random" else np.zeros(2)
    return np.asarray(policy.act(obs[None, :], deterministic=True)).reshape(-1)[:2]
