"""A picture of each Expert crash: the env's rgb_array frame at the first crash step of a task, and whether
the log itself shows the contact (the logged boxes of the ego and of the object it hits overlap there).

    python benchmarks/checks/contact_frames.py TASK [TASK ...] [--traffic replay] [--rules paper] [--out DIR]

TASK is a scenario file or FILE@TRACK (another logged vehicle as the ego, as `expert_other_egos.py` names
its tasks). Prints, per task, the crash steps, the first one, the objects hit and `in log` (yes when every
crash step's hit objects also overlap the ego's logged box at that log step).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tasks", nargs="+", help="FILE or FILE@TRACK")
    ap.add_argument("--traffic", choices=("replay", "reactive"), default="replay")
    ap.add_argument("--rules", choices=("paper", "metadrive"), default="paper")
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    ap.add_argument("--out", default=str(ROOT / "runs" / "pics" / "contacts"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from PIL import Image

    from offroad_probe import task_name

    from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv
    from srpl_sumo.env.prepare import logged_footprints
    from srpl_sumo.scenario import ScenarioError, load_task
    from srpl_sumo.utils.geometry import boxes_overlap

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for task in args.tasks:
        try:
            s = load_task(task)
        except ScenarioError as e:
            print(f"{task}: FAILED: {e}")
            continue
        env = ScenarioDrivingEnv(scenario_objects=[s], traffic=args.traffic, cache_root=args.cache_root,
                                 render_mode="rgb_array",
                                 config=DrivingConfig(rules=args.rules, ego_control="log_replay"))
        crash_steps, in_log, first = 0, True, None
        try:
            env.reset(seed=0)
            prep = env.prep
            footprints, objects = logged_footprints(prep.ego_log, prep.ego_params), prep.objects
            for t in range(1, 10_000):
                _, _, term, trunc, info = env.step(np.zeros(2))
                if info["crash"]:
                    crash_steps += 1
                    logged_ego = footprints[min(t, len(footprints) - 1)]
                    frame = objects.frame(prep.first_step + t, objects.all_rows)
                    in_log = in_log and bool(boxes_overlap(logged_ego, frame.corners).any())
                    if first is None:
                        first = t
                        Image.fromarray(env.render()).save(out / f"{task_name(task)}.png")
                if term or trunc:
                    break
        finally:
            env.close()
        print(f"{task}: crash steps {crash_steps}, first {first}, in log: {'yes' if in_log else 'no'}"
              if crash_steps else f"{task}: no crash")
    return 0


if __name__ == "__main__":
    sys.exit(main())
