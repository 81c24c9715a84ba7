"""MetaDrive's half of compare_metadrive.py: run with the MetaDrive peer venv's python, never the project's.

Reads a JSON job file (scenario folders, policies, horizons, weights) and prints one JSON line per episode.
Imports nothing from srpl_sumo: it runs where srpl_sumo is not installed.
"""

import json
import sys

import numpy as np


def main(job_path: str) -> None:
    from metadrive.envs.scenario_env import ScenarioEnv
    from metadrive.policy.replay_policy import ReplayEgoCarPolicy

    with open(job_path) as f:
        job = json.load(f)
    for item in job["episodes"]:
        cfg = dict(use_render=False, image_observation=False, data_directory=item["folder"], num_scenarios=1,
                   start_scenario_index=0, sequential_seed=True, reactive_traffic=job["reactive"], log_level=50,
                   horizon=item["horizon"], **job["weights"])
        if item["policy"] == "expert":
            cfg["agent_policy"] = ReplayEgoCarPolicy
        env = ScenarioEnv(cfg)
        try:
            env.reset(seed=0)
            action = np.asarray(job["actions"].get(item["policy"], [0.0, 0.0]), dtype=np.float32)
            ret = cost = 0.0
            n = 0
            while True:
                _, r, tm, tc, info = env.step(action)
                ret += float(r)
                cost += float(info.get("cost", 0.0))
                n += 1
                if tm or tc:
                    break
            print(json.dumps({"key": item["key"], "policy": item["policy"], "length": n, "reward": ret, "cost": cost,
                              "route_completion": float(info["route_completion"]),
                              "success": bool(info.get("arrive_dest")), "out_of_road": bool(info.get("out_of_road")),
                              "crash": bool(info.get("crash")), "max_step": bool(info.get("max_step"))}), flush=True)
        finally:
            env.close()


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] in ("-h", "--help"):
        print("usage: metadrive_side.py JOB_JSON\n\n" + __doc__)
        sys.exit(0 if sys.argv[1:2] in (["-h"], ["--help"]) else 2)
    main(sys.argv[1])
