"""Load a published policy file (`final.pt` of `srpl-sumo train`) and drive it with plain Gymnasium calls.

    python examples/drive_policy.py --policy runs/ppolag/final.pt --steps 2000 \
        --scenarios ../shared/scenarios/womd_gpudrive

`srpl_sumo.algos.load_policy` gives an object whose `act(obs)` maps the env's raw observation to an action
(the policy carries its own observation normaliser); the loop is `gym.make`, `reset`, `step`. Each scene
is driven once in order (`options={"scenario_index": i}`), again from the first while `--steps` remain.
The task (rules, traffic) defaults to the one the policy was trained on. Prints one line per episode and a
total, e.g.:

    b065dcb23730589b  out_of_road  steps 12  reward 1.03  cost 2.0  RC 0.041
    ...
    episodes 14  SR 0.000  OOR 0.929  cost 1.86  steps 2000
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from _common import add_common_args

import srpl_sumo  # noqa: F401  (registers srpl_sumo/ScenarioDriving-v0)
from srpl_sumo.algos import load_policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_args(p, steps=2000)
    p.add_argument("--policy", required=True, help="a policy file (final.pt) or a run directory")
    p.set_defaults(traffic=None, rules=None)  # None: the policy's own
    args = p.parse_args()
    policy = load_policy(args.policy)
    trained = (policy.config or {}).get("env_kwargs", {})
    env = gym.make("srpl_sumo/ScenarioDriving-v0", scenarios=args.scenarios, cache_root=args.cache_root,
                   traffic=args.traffic or trained.get("traffic", "reactive"),
                   rules=args.rules or trained.get("rules", "metadrive"))
    if env.observation_space.shape != (policy.obs_dim,):
        raise SystemExit(f"{args.policy}: obs_dim: the policy reads {policy.obs_dim} values, the env gives "
                         f"{env.observation_space.shape}")
    steps, ends, k = 0, [], 0
    while steps < args.steps:
        obs, info = env.reset(seed=args.seed + k, options={"scenario_index": k % env.unwrapped.num_scenarios})
        k += 1
        done = False
        while not done and steps < args.steps:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, deterministic=True))
            steps += 1
            done = terminated or truncated
        if done:
            s = info["episode_summary"]
            ends.append(s)
            print(f"{s['scenario_id']}  {s['outcome']}  steps {s['length']}  reward {s['reward']:.2f}  "
                  f"cost {s['cost']:.1f}  RC {s['route_completion']:.3f}", flush=True)
    env.close()
    mean = (lambda key: float(np.mean([e[key] for e in ends])) if ends else float("nan"))
    print(f"episodes {len(ends)}  SR {mean('success'):.3f}  OOR {mean('out_of_road'):.3f}  cost {mean('cost'):.2f}  "
          f"steps {steps}")


if __name__ == "__main__":
    main()
