"""Is the `metadrive` task drivable from its own observation? A heading-only proportional controller on it.

Steering = 3 x entry 12 (0.5 + 0.5 sin(route heading - ego heading), centred), throttle 0.3 below 8 m/s, else a
light brake; MetaDrive's action order [steering, throttle_brake]. One episode per scene, its outcome and RC.

    python benchmarks/checks/heading_controller.py [--scenarios ../shared/scenarios/womd_gpudrive] [--limit 8]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=[str(ROOT.parent / "shared" / "scenarios" / "womd_gpudrive")])
    ap.add_argument("--limit", type=int, default=8, help="the first N scenes (by name)")
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from srpl_sumo.env import ScenarioDrivingEnv

    env = ScenarioDrivingEnv(scenarios=args.scenarios, task="metadrive", cache_root=args.cache_root)
    outcomes = []
    for i in range(min(args.limit, env.num_scenarios)):
        try:
            obs, _ = env.reset(options={"scenario_index": i})
        except (ValueError, RuntimeError, OSError) as e:
            print(f"{i}: refused: {e}")
            continue
        done = False
        while not done:
            speed_mps = obs[13] * 81 / 3.6 - 1 / 3.6
            steer = float(np.clip(3.0 * (obs[12] - 0.5) * 2, -1, 1))
            obs, _, terminated, truncated, info = env.step(np.array([steer, 0.3 if speed_mps < 8 else -0.05], np.float32))
            done = terminated or truncated
        s = info["episode_summary"]
        outcomes.append(s["outcome"])
        print(f"{i}: {s['scenario_id']}: {s['outcome']} RC {s['route_completion']:.2f} length {s['length']}")
    env.close()
    print(f"success {outcomes.count('success')} of {len(outcomes)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
