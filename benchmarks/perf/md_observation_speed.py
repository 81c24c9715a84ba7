"""The metadrive observation's cost inside the env step, A/B in one process: this tree's observation, the
first version (`tests/env/metadrive_obs_reference.py`, main 5efdcba) swapped in, and the paper observation.

Same scenes, same random actions, replayed traffic, rounds interleaved (the machine may be shared and
loaded: compare within a round). CPU ms per step of the whole step and of `_observe`.

    python benchmarks/perf/md_observation_speed.py [--scenarios DIR] [--steps 400] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _run(env, steps: int, swap_reference: bool) -> tuple[float, float]:
    """(step ms, _observe ms), CPU time, over `steps` random-action steps with resets."""
    from env.metadrive_obs_reference import ReferenceObservation

    inner, spent = env._observe, [0.0]

    def observe(*a, **k):
        if swap_reference and not isinstance(env.prep.metadrive_observation, ReferenceObservation):
            fast = env.prep.metadrive_observation
            ref = ReferenceObservation(fast.route.start[:1], np.zeros((0, 4)))
            ref.route, ref.checkpoints, ref.side, ref.lidar = fast.route, fast.checkpoints, fast.side, fast.lidar
            first = ref.observe
            ref.observe = lambda *b: first(*b[:9])  # the first version takes no rows
            env.prep.metadrive_observation = ref
        t = time.process_time()
        out = inner(*a, **k)
        spent[0] += time.process_time() - t
        return out

    env._observe = observe
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    total = 0.0
    for _ in range(steps):
        t = time.process_time()
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
        total += time.process_time() - t
        if term or trunc:
            env.reset()
    return 1e3 * total / steps, 1e3 * spent[0] / steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default=str(ROOT.parent / "shared" / "scenarios" / "womd_scenarionet"))
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    args = ap.parse_args()
    sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
    from srpl_sumo.env import ScenarioDrivingEnv
    from srpl_sumo.env.config import task_config

    variants = (("metadrive (this tree)", "metadrive", False), ("metadrive (first version)", "metadrive", True),
                ("paper", "paper", False))
    print("| round | observation | step ms (CPU) | _observe ms (CPU) | steps/s (CPU) |")
    print("|---|---|---|---|---|")
    for r in range(args.rounds):
        for name, task, swap in variants:
            env = ScenarioDrivingEnv(scenarios=args.scenarios, traffic="replay", config=task_config(task),
                                     cache_root=args.cache_root)
            step_ms, obs_ms = _run(env, args.steps, swap)
            env.close()
            print(f"| {r} | {name} | {step_ms:.3f} | {obs_ms:.3f} | {1e3 / step_ms:.0f} |")
    print(f"\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
