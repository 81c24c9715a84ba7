"""Same seed and same actions give identical observations in two fresh processes (real SUMO each).

In-process repeat runs cannot catch state that differs between interpreters (hash seeds, set/dict
order, SUMO's RNG, the conversion cache), so each rollout runs in its own new Python, the second one
with a different PYTHONHASHSEED, and reads the conversion the first one cached.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

CHILD = """
import json, sys
import numpy as np
from srpl_sumo.env import ScenarioDrivingEnv
from srpl_sumo.scenario.synthetic import generate_set

spec = json.loads(sys.argv[1])
env = ScenarioDrivingEnv(scenario_objects=generate_set("womd-like", 2, seed=5), traffic=spec["traffic"],
                         cache_root=spec["cache"], sampling="random")
actions = np.random.default_rng(spec["action_seed"]).uniform(-0.3, 0.3, size=(spec["steps"], 2))
obs, info = env.reset(seed=spec["seed"])
rows, scenario_ids = [obs], [info["scenario_id"]]
for a in actions:
    obs, reward, term, trunc, info = env.step(a)
    rows.append(obs)
    if term or trunc:
        obs, info = env.reset()
        rows.append(obs)
        scenario_ids.append(info["scenario_id"])
env.close()
np.save(spec["out"], np.array(rows))
print(json.dumps(scenario_ids))
"""


def _rollout_in_fresh_process(tmp_path, name: str, hash_seed: str, traffic: str) -> tuple[np.ndarray, list]:
    out = tmp_path / f"{name}.npy"
    spec = {"traffic": traffic, "cache": str(tmp_path / "sumo_nets"), "action_seed": 3, "steps": 120, "seed": 7,
            "out": str(out)}
    env = dict(os.environ, PYTHONHASHSEED=hash_seed)
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec)], capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    return np.load(out), json.loads(done.stdout.strip().splitlines()[-1])


def test_two_fresh_processes_give_identical_observations(tmp_path):
    a, ids_a = _rollout_in_fresh_process(tmp_path, "a", "1", "reactive")
    b, ids_b = _rollout_in_fresh_process(tmp_path, "b", "2", "reactive")
    assert ids_a == ids_b
    assert a.shape == b.shape and a.shape[0] > 120  # at least one reset inside the rollout
    assert (a[:, :120] < 1.0).any()  # the lidar saw traffic, so SUMO's vehicles are part of what is compared
    np.testing.assert_array_equal(a, b)
