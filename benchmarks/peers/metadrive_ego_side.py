"""The MetaDrive half of the ego-response runs: drives ScenarioEnv's ego with given action sequences, no traffic.

Run only with the MetaDrive venv's python, by `fit_metadrive_ego.py` and `metadrive_response.py`, as
`PEER metadrive_ego_side.py JOB.json`. JOB holds `folder` (a ScenarioNet dataset folder with its summary),
`num_scenarios`, and `runs`: `{"name", "seed", "actions": [[steering, throttle_brake], ...]}`. Per run it
resets to scenario `seed` (MetaDrive's seed is the scenario index in the folder), steps the actions and
prints one JSON line: the start state, the ego's drawn engine/brake forces, and per step x, y, heading,
speed. Episode ends are ignored (the physics runs on: out of road must not cut a trace short).
"""

from __future__ import annotations

import json
import sys


def run(env, seed: int, actions: list) -> dict:
    env.reset(seed=seed)
    agent = env.agent
    trace = [state(agent)]
    for a in actions:
        env.step(a)
        trace.append(state(env.agent))
    cfg = env.agent.config
    return {"seed": seed, "scenario_id": env.engine.data_manager.current_scenario["id"],
            "max_engine_force": float(cfg["max_engine_force"]), "max_brake_force": float(cfg["max_brake_force"]),
            "mass_kg": float(env.agent.mass) if hasattr(env.agent, "mass") else None,
            "length_m": float(env.agent.LENGTH), "width_m": float(env.agent.WIDTH), "trace": trace}


def state(agent) -> list[float]:
    x, y = agent.position
    return [round(float(x), 5), round(float(y), 5), round(float(agent.heading_theta), 6), round(float(agent.speed), 5)]


def main() -> int:
    job = json.loads(open(sys.argv[1]).read())
    from metadrive.envs.scenario_env import ScenarioEnv

    env = ScenarioEnv({"use_render": False, "data_directory": job["folder"], "num_scenarios": job["num_scenarios"],
                       "no_traffic": True, "log_level": 50, "horizon": 100000, "sequential_seed": True})
    failed = 0
    for r in job["runs"]:
        try:
            out = run(env, int(r["seed"]), r["actions"])
            print(json.dumps({"name": r["name"], **out}), flush=True)
        except Exception as e:  # a batch goes on: report the run and continue
            failed += 1
            print(json.dumps({"name": r["name"], "seed": r["seed"], "error": f"{type(e).__name__}: {e}"}), flush=True)
    env.close()
    return 1 if failed == len(job["runs"]) else 0


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] in ("-h", "--help"):
        print("usage: metadrive_ego_side.py JOB_JSON   (MetaDrive's half of the ego-response runs; run with the "
              "MetaDrive venv's python)")
        raise SystemExit(0 if sys.argv[1:2] in (["-h"], ["--help"]) else 2)
    raise SystemExit(main())
