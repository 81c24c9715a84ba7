"""MetaDrive's half of md_replay_all.py: run with the MetaDrive venv's python, never the project's.

`python metadrive_replay_side.py DIR` loads every scene of the ScenarioNet folder DIR in one ScenarioEnv
(sequential seeds), replays the logged ego (ReplayEgoCarPolicy) through every logged step, whatever ends the
episode first, and prints one JSON line per scene: steps replayed of the log's, the first end reason, and how
far the ego ends from its last logged position. A scene MetaDrive refuses is a line with its error.
Imports nothing from srpl_sumo.
"""

import json
import pickle
import sys
import time
import traceback
from pathlib import Path

import numpy as np

END_KEYS = ("arrive_dest", "out_of_road", "crash_vehicle", "crash_object", "crash_human", "max_step")


def make_env(folder: str, n: int):
    from metadrive.envs.scenario_env import ScenarioEnv
    from metadrive.policy.replay_policy import ReplayEgoCarPolicy

    return ScenarioEnv({"use_render": False, "image_observation": False, "data_directory": folder,
                        "num_scenarios": n, "start_scenario_index": 0, "sequential_seed": True,
                        "agent_policy": ReplayEgoCarPolicy, "horizon": None, "log_level": 50})


def replay(env, seed: int) -> dict:
    t0 = time.perf_counter()
    env.reset(seed=seed)
    sd = env.engine.data_manager.current_scenario
    length = int(sd["length"])
    track = sd["tracks"][sd["metadata"]["sdc_id"]]["state"]
    valid = np.asarray(track["valid"]).astype(bool)
    last = int(np.flatnonzero(valid)[-1])
    first_end, steps = None, 0
    for _ in range(last):  # step k moves the ego to logged step k
        _, _, tm, tc, info = env.step(np.zeros(2, np.float32))
        steps += 1
        if first_end is None and (tm or tc):
            first_end = ",".join(k for k in END_KEYS if info.get(k)) or "other"
    end_xy = np.asarray(env.agent.position)[:2]
    err = float(np.hypot(*(end_xy - np.asarray(track["position"])[last, :2])))
    return {"file": env.engine.data_manager.current_scenario_file_name, "scenario_id": str(sd["metadata"]["scenario_id"]),
            "log_steps": length, "ego_last_valid_step": last, "steps_replayed": steps, "first_end": first_end,
            "end_error_m": round(err, 3), "route_completion": float(info["route_completion"]) if steps else 0.0,
            "wall_s": round(time.perf_counter() - t0, 3)}


def main(folder: str) -> None:
    with open(Path(folder) / "dataset_summary.pkl", "rb") as f:  # our own export: written by srpl-sumo export
        names = list(pickle.load(f))
    env = None
    for seed, name in enumerate(names):
        try:
            env = env or make_env(folder, len(names))
            print(json.dumps(replay(env, seed)), flush=True)
        except Exception as e:  # noqa: BLE001 -- one refused scene must not stop the batch
            print(json.dumps({"file": name, "error": f"{type(e).__name__}: {e}",
                              "where": traceback.format_exc().splitlines()[-3:]}), flush=True)
            if env is not None:
                try:
                    env.close()
                except Exception as close_error:  # noqa: BLE001 -- a broken env is dropped either way
                    print(json.dumps({"file": name, "close_error": str(close_error)}), file=sys.stderr)
            env = None
    if env is not None:
        env.close()


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] in ("-h", "--help"):
        print("usage: metadrive_replay_side.py FOLDER   (MetaDrive's half of md_replay_all.py; run with the MetaDrive venv's python)")
        sys.exit(0 if sys.argv[1:2] in (["-h"], ["--help"]) else 2)
    main(sys.argv[1])
