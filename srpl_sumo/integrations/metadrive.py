"""MetaDrive 0.4.3's ScenarioEnv as a Gymnasium env this project's trainer and policies use (issue 26).

The only module that imports MetaDrive; it runs in the MetaDrive venv (`srpl_sumo.utils.peers`), with torch and
this package on the path, never in the project's own. `MetaDriveScenarioEnv` keeps ScenarioEnv's observation
(`LidarStateObservation`, 161 values) and action ([steering, throttle/brake] in [-1, 1]) unchanged, so a policy
trained here under `task="metadrive"` drives it as is, and one trained on it drives here. What it adds is what
the trainer reads: a float `info["cost"]` every step and, on an episode's last step, `info["episode_summary"]` with
reward, cost, length, route completion and the one outcome (success, out of road, crash, time out).

    python -m srpl_sumo.integrations.metadrive train --data DIR --algo ppo_lag --steps 3000 --out RUN
    python -m srpl_sumo.integrations.metadrive drive --policy RUN --data DIR --horizons JSON
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np


def _wrap_to_pi(x: float) -> float:
    """metadrive.utils.math.wrap_to_pi: into (-pi, pi]."""
    a = x % (2 * np.pi)
    return a - 2 * np.pi * (a > np.pi)


MODULE = "srpl_sumo.integrations.metadrive"  # not __name__: it is "__main__" under `python -m`
ENV_ID = "SRPLMetaDrive-v0"
MAKE_ID = f"{MODULE}:{ENV_ID}"
"""What `gymnasium.make` (and `TrainConfig.env_id`) takes: the module prefix imports it in worker processes."""
OUTCOME_KEYS = (("success", "arrive_dest"), ("out_of_road", "out_of_road"), ("crash", "crash"),
                ("time_out", "max_step"))
"""MetaDrive's done order: an episode's one outcome is the first of these whose flag is set on its last step."""


def scenario_count(data_directory: str | Path) -> int:
    """How many scenes the folder's `dataset_summary.pkl` lists (our export or ScenarioNet's)."""
    from srpl_sumo.scenario.safe_pickle import restricted_load

    return len(restricted_load(Path(data_directory) / "dataset_summary.pkl"))


class MetaDriveScenarioEnv(gym.Env):
    """ScenarioEnv over one ScenarioNet folder, through the Gymnasium API.

    Description: MetaDrive drives the logged ego's scene; traffic is replayed (or reactive). Observation
    Space: ScenarioEnv's own Box (161,). Action Space: Box(-1, 1, (2,)) = [steering, throttle/brake].
    Rewards and cost: ScenarioEnv's, with `weights` (config entries, e.g. those of rules="metadrive") applied.
    Episode End: ScenarioEnv's done function; `horizon` steps at most (None: MetaDrive's own end).
    Arguments: `data_directory`, `num_scenarios` (None: all the summary lists), `start_scenario_index`,
    `sequential` (scenes in order from the first reset, else drawn with `self.np_random`), `reactive_traffic`,
    `horizon`, `weights`. `reset(options={"scenario_index": i, "max_steps": n})` picks a scene and truncates
    its episode after n steps (the step budget of the same episode here).
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, data_directory: str, num_scenarios: int | None = None, start_scenario_index: int = 0,
                 sequential: bool = False, reactive_traffic: bool = False, horizon: int | None = None,
                 weights: dict[str, Any] | None = None) -> None:
        from metadrive.envs.scenario_env import ScenarioEnv

        self.num_scenarios = int(num_scenarios or scenario_count(data_directory) - start_scenario_index)
        self.start = int(start_scenario_index)
        self.sequential = bool(sequential)
        cfg = dict(use_render=False, image_observation=False, data_directory=str(data_directory),
                   num_scenarios=self.num_scenarios, start_scenario_index=self.start, sequential_seed=True,
                   reactive_traffic=bool(reactive_traffic), log_level=50, **(weights or {}))
        if horizon is not None:
            cfg["horizon"] = int(horizon)
        self.md = ScenarioEnv(cfg)
        self.observation_space = gym.spaces.Box(0.0, 1.0, self.md.observation_space.shape, np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._next = 0
        self._max_steps: int | None = None
        self._totals = {"reward": 0.0, "cost": 0.0, "length": 0}
        self._crashed = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "scenario_index" in options:
            index = int(options["scenario_index"])
        elif self.sequential:
            index = self._next
        else:
            index = int(self.np_random.integers(self.num_scenarios))
        self._next = (index + 1) % self.num_scenarios
        self._max_steps = int(options["max_steps"]) if options and options.get("max_steps") else None
        obs, info = self.md.reset(seed=self.start + index % self.num_scenarios)
        self._totals = {"reward": 0.0, "cost": 0.0, "length": 0}
        self._crashed = False
        info = dict(info)
        info["scenario_index"] = index
        return np.asarray(obs, np.float32), info

    def _reward_terms(self, reward: float) -> dict[str, float]:
        """ScenarioEnv.reward_function's terms for the step just taken, from the state it read (the navigation's
        longitudes, lateral and reference heading, the action, the crash and line flags), named as this project's
        env names its own (`reward_progress` ...): they sum to MetaDrive's reward, so a run here and one in MetaDrive
        can be compared term by term (`episode_summary["sum_reward_*"]`)."""
        cfg, v = self.md.config, self.md.agent
        nav = v.navigation
        terms = {"reward_progress": cfg["driving_reward"] * (nav.current_longitude - nav.last_longitude),
                 "reward_lateral": -abs(nav.current_lateral) / cfg["max_lateral_dist"] * cfg["lateral_penalty"],
                 "reward_heading": -_wrap_to_pi(abs(v.heading_theta - nav.current_heading_theta_at_long)) / np.pi
                 * cfg["heading_penalty"],  # MetaDrive wraps the absolute difference
                 "reward_steering": min(1 / max(v.speed, 1e-2) - abs(v.current_action[0]), 0)
                 * cfg["steering_range_penalty"]}
        dense = sum(terms.values())
        clamped = max(dense, 0.0) if cfg["no_negative_reward"] else dense
        step = clamped
        for flag, key in (("crash_vehicle", "crash_vehicle_penalty"), ("crash_object", "crash_object_penalty"),
                          ("crash_human", "crash_human_penalty")):
            if getattr(v, flag):
                step = -cfg[key]
        if v.on_yellow_continuous_line or v.crash_sidewalk or v.on_white_continuous_line:
            step = -cfg["on_lane_line_penalty"]
        terms.update(reward_clamp=clamped - dense, reward_event=step - clamped, reward_terminal=float(reward) - step)
        return {k: float(x) for k, x in terms.items()}

    def step(self, action):
        obs, r, tm, tc, info = self.md.step(np.asarray(action, np.float32))
        info = dict(info)
        info["cost"] = float(info.get("cost", 0.0))
        terms = self._reward_terms(r)
        info.update(terms)
        for k, x in terms.items():
            self._totals[f"sum_{k}"] = self._totals.get(f"sum_{k}", 0.0) + x
        self._totals["reward"] += float(r)
        self._totals["cost"] += info["cost"]
        self._totals["length"] += 1
        self._crashed = self._crashed or bool(info.get("crash"))
        if self._max_steps is not None and self._totals["length"] >= self._max_steps and not tm:
            tc = info["max_step"] = True
        if tm or tc:
            outcome = next((name for name, key in OUTCOME_KEYS if info.get(key)), "time_out")
            info["episode_summary"] = {**self._totals, "route_completion": float(info.get("route_completion", 0.0)),
                               "success": outcome == "success", "out_of_road": outcome == "out_of_road",
                               "crash": self._crashed, "outcome": outcome,
                               "scenario_id": str(self.md.engine.data_manager.current_scenario_id)}
        return np.asarray(obs, np.float32), float(r), bool(tm), bool(tc), info

    def close(self) -> None:
        self.md.close()


def _register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point=f"{MODULE}:MetaDriveScenarioEnv")


_register()


def drive(policy_path: str, data_directory: str, horizons: dict[str, int] | None = None,
          weights: dict[str, Any] | None = None, reactive: bool = False) -> list[dict]:
    """One deterministic episode per scene of the folder by the policy file, in summary order: per scene the
    outcome, route completion, cost, length and reward (`info["episode_summary"]`)."""
    from srpl_sumo.algos.policy import load_policy
    from srpl_sumo.scenario.safe_pickle import restricted_load

    policy = load_policy(policy_path)
    names = list(restricted_load(Path(data_directory) / "dataset_summary.pkl"))
    env = MetaDriveScenarioEnv(data_directory, reactive_traffic=reactive, weights=weights)
    if policy.obs_dim != env.observation_space.shape[0]:
        raise ValueError(f"{policy_path}: obs_dim {policy.obs_dim} != MetaDrive's {env.observation_space.shape[0]}")
    rows = []
    try:
        for i, name in enumerate(names):
            obs, _ = env.reset(options={"scenario_index": i, "max_steps": (horizons or {}).get(name)})
            while True:
                obs, _, tm, tc, info = env.step(policy.act(obs))
                if tm or tc:
                    break
            rows.append({"file": name, **info["episode_summary"]})
    finally:
        env.close()
    return rows


def train_on_metadrive(data_directory: str, out: str, algo: str = "ppo_lag", steps: int = 3000,
                       steps_per_epoch: int = 1000, seed: int = 0, cost_limit: float | None = None,
                       weights: dict[str, Any] | None = None, horizon: int | None = None,
                       hidden: tuple[int, ...] | None = None) -> Path:
    """`srpl_sumo.algos.train` on MetaDriveScenarioEnv: the same learner and config as a run here."""
    from srpl_sumo.algos import TrainConfig, train
    from srpl_sumo.algos.config import DRIVING_COST_LIMIT

    env_kwargs = {"data_directory": str(Path(data_directory).resolve()), "weights": weights or {}, "horizon": horizon}
    extra = {"hidden_sizes": tuple(hidden)} if hidden else {}
    config = TrainConfig(algo=algo, env_id=MAKE_ID, env_kwargs=env_kwargs, total_steps=steps,
                         steps_per_epoch=steps_per_epoch, seed=seed, torch_threads=1,
                         cost_limit=DRIVING_COST_LIMIT if cost_limit is None else cost_limit, **extra)
    return train(config, out, progress=False)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m srpl_sumo.integrations.metadrive", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train a learner of this project on MetaDrive's ScenarioEnv")
    t.add_argument("--data", required=True)
    t.add_argument("--algo", default="ppo_lag")
    t.add_argument("--steps", type=int, default=3000)
    t.add_argument("--steps-per-epoch", type=int, default=1000)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--cost-limit", type=float, default=None)
    t.add_argument("--hidden", type=int, nargs="+", default=None)
    t.add_argument("--weights", default=None, help="JSON file of ScenarioEnv config entries (reward/cost weights)")
    t.add_argument("--horizon", type=int, default=None,
                   help="steps per episode at most (give one: without it an ego that stops never ends its episode)")
    t.add_argument("--out", required=True)
    d = sub.add_parser("drive", help="drive every scene of a folder with a policy file; one JSON line each")
    d.add_argument("--policy", required=True)
    d.add_argument("--data", required=True)
    d.add_argument("--horizons", default=None, help="JSON file: scene file name -> step budget")
    d.add_argument("--weights", default=None)
    d.add_argument("--reactive", action="store_true")
    args = ap.parse_args(argv)
    weights = json.loads(Path(args.weights).read_text()) if args.weights else None
    try:
        if args.cmd == "train":
            print(train_on_metadrive(args.data, args.out, args.algo, args.steps, args.steps_per_epoch, args.seed,
                                     args.cost_limit, weights, args.horizon, args.hidden))
        else:
            horizons = json.loads(Path(args.horizons).read_text()) if args.horizons else None
            for row in drive(args.policy, args.data, horizons, weights, args.reactive):
                print(json.dumps(row), flush=True)
    except (ValueError, FileNotFoundError, OSError, pickle.UnpicklingError) as e:
        print(f"srpl_sumo.integrations.metadrive: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
