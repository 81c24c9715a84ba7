"""MetaDrive's half of md_observation.py: run with the MetaDrive peer venv's python, never the project's.

Reads a JSON job (scenario folders, output folder), replays each logged drive in ScenarioEnv
(ReplayEgoCarPolicy, replayed traffic) and writes per scenario an .npz: the observation after reset and
after every step, with the ego pose MetaDrive observed from (position, heading, speed, the heading
before the step). Imports nothing from srpl_sumo: it runs where srpl_sumo is not installed.
"""

import json
import sys

import numpy as np


def replay(folder: str, max_steps: int) -> dict:
    from metadrive.envs.scenario_env import ScenarioEnv
    from metadrive.policy.replay_policy import ReplayEgoCarPolicy

    env = ScenarioEnv(dict(use_render=False, image_observation=False, data_directory=folder, num_scenarios=1,
                           start_scenario_index=0, sequential_seed=True, reactive_traffic=False, log_level=50,
                           agent_policy=ReplayEgoCarPolicy, horizon=max_steps))
    rows = {"obs": [], "pose": [], "step": []}
    try:
        obs, _ = env.reset(seed=0)
        for k in range(max_steps + 1):
            v = env.agent
            last = v.last_heading_dir
            rows["obs"].append(np.asarray(obs, np.float64))
            rows["pose"].append([v.position[0], v.position[1], v.heading_theta, v.speed, float(np.arctan2(last[1], last[0])),
                                 v.steering])
            rows["step"].append(int(env.engine.episode_step))
            if k == max_steps:
                break
            obs, _, tm, tc, _ = env.step(np.zeros(2, np.float32))
            if tm or tc:
                v = env.agent
                last = v.last_heading_dir
                rows["obs"].append(np.asarray(obs, np.float64))
                rows["pose"].append([v.position[0], v.position[1], v.heading_theta, v.speed,
                                     float(np.arctan2(last[1], last[0])), v.steering])
                rows["step"].append(int(env.engine.episode_step))
                break
    finally:
        env.close()
    return {k: np.asarray(v) for k, v in rows.items()}


def main(job_path: str) -> None:
    with open(job_path) as f:
        job = json.load(f)
    for item in job["scenes"]:
        try:
            out = replay(item["folder"], int(item["max_steps"]))
            np.savez(item["out"], **out)
            print(json.dumps({"key": item["key"], "steps": int(len(out["step"]))}), flush=True)
        except Exception as e:  # one scene failing must not stop the batch
            print(json.dumps({"key": item["key"], "error": f"{type(e).__name__}: {e}"}), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] in ("-h", "--help"):
        print("usage: md_observation_side.py JOB_JSON   (MetaDrive's half of md_observation.py; run with the "
              "MetaDrive venv's python)")
        sys.exit(0 if sys.argv[1:2] in (["-h"], ["--help"]) else 2)
    main(sys.argv[1])
