"""MetaDrive 0.4.3's ego under constant and zero-mean random throttle, beside this project's bicycle model.

Why: a young Gaussian policy's throttle is zero-mean noise. If braking is stronger than accelerating, such a
policy slows the ego to a halt, and a policy that starts there can learn to stand still (DESIGN.md, "The
default main job, measured"). This measures whether MetaDrive's vehicle does the same, on the same
ScenarioNet files, without traffic.

It runs in the MetaDrive peer venv (../shared/tools/metadrive_peer/setup.sh .peers/metadrive); started with
another Python, it runs itself again with the peer's (`--metadrive-python`, else $SRPL_METADRIVE_PYTHON, else
the git-ignored .peers/metadrive/venv). DIR is a folder of ScenarioNet files with MetaDrive's dataset summary
beside them (mksummary.py in the same folder):

    python benchmarks/peers/metadrive_longitudinal.py DIR --scenarios 5
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

# this project's EgoParams defaults: acceleration +3 m/s^2 at action +1, -6 m/s^2 at -1, linear in between
HERE_ACCEL, HERE_BRAKE = 3.0, 6.0


def here_mean_accel(std: float, rng: np.random.Generator, n: int = 200_000) -> float:
    """Mean commanded acceleration of clipped zero-mean Gaussian throttle in this project's ego (no speed floor)."""
    a = np.clip(rng.normal(0.0, std, n), -1.0, 1.0)
    return float(np.mean(np.where(a >= 0, a * HERE_ACCEL, a * HERE_BRAKE)))


def _in_peer(explicit: str | None) -> int:
    """Run this script again with the MetaDrive peer's Python (same arguments, an argument list)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from srpl_sumo.utils.peers import peer_python

    try:
        peer = peer_python("metadrive", explicit)
    except FileNotFoundError as exc:
        print(f"metadrive_longitudinal: {exc}", file=sys.stderr)
        return 2
    return subprocess.run([str(peer), str(Path(__file__).resolve()), *sys.argv[1:]], check=False).returncode


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data", help="ScenarioNet folder with dataset_summary.pkl")
    p.add_argument("--scenarios", type=int, default=5)
    p.add_argument("--metadrive-python", metavar="PATH", default=None,
                   help="the MetaDrive venv's python, used when this one has no metadrive")
    args = p.parse_args()
    try:
        from metadrive.envs.scenario_env import ScenarioEnv
    except ImportError:
        return _in_peer(args.metadrive_python)

    env = ScenarioEnv({"use_render": False, "data_directory": args.data, "num_scenarios": args.scenarios,
                       "no_traffic": True, "log_level": 50, "horizon": 1000})
    rng = np.random.default_rng(0)

    def speeds(throttle, seed: int, steps: int) -> np.ndarray:
        env.reset(seed=seed)
        v = [env.agent.speed]  # m/s in MetaDrive 0.4.3 (the norm of the body velocity; speed_km_h is km/h)
        for t in range(steps):
            _, _, term, trunc, _ = env.step(np.array([0.0, throttle(t)]))  # MetaDrive: [steering, throttle]
            v.append(env.agent.speed)
            if term or trunc:
                break
        return np.asarray(v)

    out: dict = {"constant throttle: MetaDrive m/s^2 over the first 0.5 s (median, min, max) | here": {}}
    for a in (-1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0):
        acc = [(v[5] - v[0]) / 0.5 for s in range(args.scenarios) if len(v := speeds(lambda t, a=a: a, s, 20)) > 5]
        here = round(a * (HERE_ACCEL if a >= 0 else HERE_BRAKE), 2)
        out["constant throttle: MetaDrive m/s^2 over the first 0.5 s (median, min, max) | here"][f"{a:+.1f}"] = (
            [round(float(np.median(acc)), 2), round(float(np.min(acc)), 2), round(float(np.max(acc)), 2)], here)
    for std in (0.6, 1.0):
        runs = [speeds(lambda t, std=std: float(np.clip(rng.normal(0.0, std), -1, 1)), s, 60)
                for s in range(args.scenarios) for _ in range(3)]
        out[f"gaussian throttle, std {std}, 6 s"] = {
            "MetaDrive mean accel m/s^2": round(float(np.mean([(v[-1] - v[0]) / (0.1 * (len(v) - 1)) for v in runs])), 2),
            "start speed m/s": round(float(np.mean([v[0] for v in runs])), 2),
            "end speed m/s": round(float(np.mean([v[-1] for v in runs])), 2),
            "here: mean commanded accel m/s^2": round(here_mean_accel(std, rng), 2)}
    env.close()
    for section, rows in out.items():
        print(section)
        for key, value in rows.items():
            print(f"  {key}: {json.dumps(value)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
