"""Stable-Baselines3 PPO (its defaults) on the driving env: SubprocVecEnv, Monitor, VecNormalize, info["cost"].

    pip install -e ".[sb3]"
    python examples/sb3_ppo.py --steps 4096 --scenarios ../shared/scenarios/womd_gpudrive --out runs/sb3_demo

libsumo runs one simulation per process, so every env lives in its own SubprocVecEnv worker and the script
starts them under `if __name__ == "__main__":`. SB3's Monitor owns `info["episode"]` (r, l, t); the env's
own summary (outcome, route completion, cost) is `info["episode_summary"]`, and the per-step cost is
`info["cost"]`, which a callback sums per episode. `--out` holds `last.zip` (the model) and
`last_vecnormalize.npz` (VecNormalize's statistics, no pickle), written every `--checkpoint-every` steps:
the same command resumes from them. With `--eval-scenarios`, the final policy (deterministic) drives each
of those scenes once through `srpl_sumo.evaluation.evaluate_policy`, the function `srpl-sumo evaluate` uses.

Prints one line per rollout, then the evaluation, e.g.:

    rollout steps 4096  fps 146  episodes 31  return 3.42  cost 1.94  SR 0.032  OOR 0.839
    saved runs/sb3_demo/last.zip at 4096 steps
    eval episodes 10  SR 0.000  OOR 1.000  crash 0.100  cost 2.20  RC 0.081
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import numpy as np
from _common import add_common_args, summary_line
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

from srpl_sumo.utils.io import atomic_write_json


def make_env(scenarios: list[str], traffic: str, rules: str, cache_root: str, rank: int, seed: int):
    """A thunk SubprocVecEnv calls in its worker: the env is built (and libsumo imported) there, not here."""

    def thunk():
        from srpl_sumo.env import ScenarioDrivingEnv

        env = ScenarioDrivingEnv(scenarios, traffic=traffic, rules=rules, cache_root=cache_root)
        env.reset(seed=seed + rank)
        return Monitor(env)

    return thunk


class CostAndCheckpoint(BaseCallback):
    """Sums `info["cost"]` per episode, reads the env's `info["episode_summary"]` at episode ends, prints a line
    per rollout (and appends it to progress.csv), and saves the model + VecNormalize statistics for resume."""

    def __init__(self, out: Path, every: int) -> None:
        super().__init__()
        self.out, self.every, self.next_save = out, every, 0
        self.ep_cost: np.ndarray | None = None
        self.ends: list[dict] = []
        self.t0 = time.perf_counter()
        self.steps0 = 0

    def _on_training_start(self) -> None:
        self.ep_cost = np.zeros(self.training_env.num_envs)
        self.next_save = self.num_timesteps + self.every
        self.steps0 = self.num_timesteps

    def _on_step(self) -> bool:
        for i, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"])):
            self.ep_cost[i] += float(info["cost"])
            if done:
                summary = info.get("episode_summary", {})
                self.ends.append({"return": info["episode"]["r"], "cost": self.ep_cost[i],
                                  "success": bool(summary.get("success")), "oor": bool(summary.get("out_of_road"))})
                self.ep_cost[i] = 0.0
        if self.num_timesteps >= self.next_save:
            save(self.model, self.out)
            self.next_save = self.num_timesteps + self.every
        return True

    def _on_rollout_end(self) -> None:
        ends, self.ends = self.ends, []
        row = {"steps": self.num_timesteps, "fps": (self.num_timesteps - self.steps0) / (time.perf_counter() - self.t0),
               "episodes": len(ends), **{k: float(np.mean([e[k] for e in ends])) if ends else float("nan")
                                         for k in ("return", "cost", "success", "oor")}}
        print(f"rollout steps {row['steps']}  fps {row['fps']:.0f}  episodes {row['episodes']}  return "
              f"{row['return']:.2f}  cost {row['cost']:.2f}  SR {row['success']:.3f}  OOR {row['oor']:.3f}", flush=True)
        path = self.out / "progress.csv"
        new = not path.exists()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)


def save(model: PPO, out: Path) -> None:
    """The model zip and VecNormalize's running statistics (npz: no pickle), each written then renamed."""
    model.save(out / "last.tmp.zip")
    os.replace(out / "last.tmp.zip", out / "last.zip")
    vn = model.get_vec_normalize_env()
    np.savez(out / "last_vecnormalize.tmp.npz", obs_mean=vn.obs_rms.mean, obs_var=vn.obs_rms.var,
             obs_count=vn.obs_rms.count, ret_mean=vn.ret_rms.mean, ret_var=vn.ret_rms.var, ret_count=vn.ret_rms.count)
    os.replace(out / "last_vecnormalize.tmp.npz", out / "last_vecnormalize.npz")
    print(f"saved {out / 'last.zip'} at {model.num_timesteps} steps", flush=True)


def load_stats(vn: VecNormalize, path: Path) -> None:
    with np.load(path) as z:
        vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = z["obs_mean"], z["obs_var"], float(z["obs_count"])
        vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = z["ret_mean"], z["ret_var"], float(z["ret_count"])


class SB3Policy:
    """An SB3 model + frozen VecNormalize statistics behind `act(obs (B, D), deterministic)`, what
    `evaluate_policy` drives."""

    def __init__(self, model: PPO, vn: VecNormalize) -> None:
        self.model, self.vn = model, vn

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        action, _ = self.model.predict(self.vn.normalize_obs(np.asarray(obs, np.float32)), deterministic=deterministic)
        return np.asarray(action, np.float32)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_args(p, steps=4096)
    p.add_argument("--workers", type=int, default=2, help="SubprocVecEnv processes (one SUMO each)")
    p.add_argument("--out", type=Path, default=Path("runs/sb3_ppo"))
    p.add_argument("--checkpoint-every", type=int, default=20_000, help="env steps between saves")
    p.add_argument("--eval-scenarios", nargs="+", default=None, help="held-out scenes for the final policy")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    vec = SubprocVecEnv([make_env(args.scenarios, args.traffic, args.rules, args.cache_root, i, args.seed)
                         for i in range(args.workers)])
    vec = VecNormalize(vec)
    if (args.out / "last.zip").exists():
        model = PPO.load(args.out / "last.zip", env=vec, device="cpu")
        load_stats(vec, args.out / "last_vecnormalize.npz")
        print(f"resumed {args.out / 'last.zip'} at {model.num_timesteps} steps", flush=True)
    else:
        model = PPO("MlpPolicy", vec, seed=args.seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    remaining = max(0, args.steps - model.num_timesteps)
    if remaining:  # learn() resets the envs, which moves VecNormalize's statistics even with nothing to train
        model.learn(remaining, callback=CostAndCheckpoint(args.out, args.checkpoint_every), reset_num_timesteps=False)
        save(model, args.out)
    train_s = time.perf_counter() - t0
    vec.close()
    if args.eval_scenarios:
        from srpl_sumo.env import DrivingConfig
        from srpl_sumo.evaluation.episodes import evaluate_policy

        vec.training = False
        df = evaluate_policy(SB3Policy(model, vec), args.eval_scenarios, traffic=args.traffic,
                             config=DrivingConfig(rules=args.rules), seed=args.seed, cache_root=args.cache_root,
                             progress=False)
        df.to_csv(args.out / "eval.csv", index=False)
        print("eval " + summary_line(df), flush=True)
    timing = args.out / "train_time.json"  # wall time summed over resumed calls
    before = json.loads(timing.read_text())["train_s"] if timing.exists() else 0.0
    atomic_write_json(timing, {"steps": model.num_timesteps, "train_s": before + train_s})


if __name__ == "__main__":
    main()
