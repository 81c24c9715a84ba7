"""Where a policy's two episodes part: its MetaDrive run, step by step, set against this env.

    SRPL_METADRIVE_PYTHON=PATH python benchmarks/peers/md_obs_trace.py --policy FILE --scenarios SCENE... --out DIR

Each scene is exported (`srpl-sumo export`) and the policy file drives it deterministically in MetaDrive 0.4.3
(its venv, a subprocess with an argument list), which records per step its observation, the ego pose it
observed from and the action. Here, under task="metadrive", the env is driven with MetaDrive's actions, in
order, and at every step two things are measured apart:

- **observation at the same pose**: this env's observation function at MetaDrive's pose, steering, last
  action and previous heading, with this env's traffic frame of that step, against MetaDrive's observation:
  per block (side detector, ego state, navigation, lidar) the largest difference and the entries over 0.02;
  what the policy does with each (the largest action difference);
- **response**: the pose this env's ego reached under the same actions, against MetaDrive's (metres,
  radians, m/s), so an observation that differs because the ego is elsewhere is told apart from one that
  differs at the same place.

`trace.csv` holds both per step; `trace.png` plots them. The printed summary gives, per scene, the first step
each block differs at the same pose and the entries that differ there, with both values.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 0.02
MAX_STEPS = 400


def record_metadrive(policy_path: str, folder: str, name: str, weights: str, horizon: int, out: str) -> None:
    """Runs in the MetaDrive venv (`--side metadrive`): the policy's episode, pose and observation per step."""
    from srpl_sumo.algos.policy import load_policy
    from srpl_sumo.integrations.metadrive import MetaDriveScenarioEnv
    from srpl_sumo.scenario.safe_pickle import restricted_load

    policy = load_policy(policy_path)
    names = list(restricted_load(Path(folder) / "dataset_summary.pkl"))
    env = MetaDriveScenarioEnv(folder, weights=json.loads(Path(weights).read_text()))
    obs, _ = env.reset(options={"scenario_index": names.index(name), "max_steps": horizon})
    rows: dict[str, list] = {"obs": [], "pose": [], "action": [], "last_action": [], "out_of_road": []}
    last = (0.0, 0.0)

    def keep(o, action, off_road) -> None:
        v = env.md.agent
        d = v.last_heading_dir
        rows["obs"].append(np.asarray(o, np.float64))
        rows["pose"].append([v.position[0], v.position[1], v.heading_theta, v.speed, math.atan2(d[1], d[0]),
                             v.steering])
        rows["action"].append(action)
        rows["last_action"].append(last)
        rows["out_of_road"].append(off_road)

    for _ in range(MAX_STEPS):
        action = np.clip(policy.act(obs), -1.0, 1.0)
        keep(obs, action, False)
        obs, _, term, trunc, info = env.step(action)
        last = (float(action[0]), float(action[1]))
        if term or trunc:
            keep(obs, np.full(2, np.nan), bool(info.get("out_of_road")))
            break
    env.close()
    np.savez(out, **{k: np.asarray(v, np.float64) for k, v in rows.items()})


def trace_here(policy_path: str, scene: Path, md: dict, cache_root: str) -> list[dict]:
    """This env under MetaDrive's actions: per step the pose gap and the observation at MetaDrive's pose."""
    from srpl_sumo.algos.policy import load_policy
    from srpl_sumo.env import ScenarioDrivingEnv
    from srpl_sumo.env.config import task_config
    from srpl_sumo.env.metadrive_obs import BLOCKS

    policy = load_policy(policy_path)
    env = ScenarioDrivingEnv(scenarios=[str(scene)], traffic="replay", cache_root=cache_root,
                             config=task_config("metadrive"))
    own, _ = env.reset(seed=0, options={"scenario_index": 0})
    prep = env.prep
    shift = prep.ego_log[0, :2] - md["pose"][0, :2]  # MetaDrive's frame: the data's, less the first ego position
    rows = []
    try:
        for k in range(len(md["obs"])):
            x, y, h, v, h_prev, steer = md["pose"][k]
            frame = env.traffic.frame(prep.first_step + env.ep.t)
            same = prep.metadrive_observation.observe(x + shift[0], y + shift[1], h, v, steer,
                                                      tuple(md["last_action"][k]), h_prev, frame.corners,
                                                      frame.kind, frame.rows)
            theirs = md["obs"][k]
            s = env.ego.state
            row = {"step": k, "pose_gap_m": float(np.hypot(s.x - x - shift[0], s.y - y - shift[1])),
                   "heading_gap_rad": float(abs(math.remainder(s.heading - h, 2 * math.pi))),
                   "speed_gap_mps": float(abs(s.speed_mps - v)),
                   "action_gap": float(np.abs(np.clip(policy.act(same), -1, 1) - np.clip(policy.act(theirs), -1, 1)).max()),
                   "md_out_of_road": bool(md["out_of_road"][k])}
            for b, sl in BLOCKS.items():
                row[f"{b}_same_pose"] = float(np.abs(same[sl] - theirs[sl]).max())
                row[f"{b}_own"] = float(np.abs(own[sl] - theirs[sl]).max())
            row["_differ"] = [(int(i), float(same[i]), float(theirs[i]))
                              for i in np.flatnonzero(np.abs(same - theirs) > TOLERANCE + 1e-6)]
            rows.append(row)
            action = md["action"][k]
            if np.isnan(action).any():
                break
            own, _, term, trunc, _ = env.step(action)
            if term or trunc:  # this env's episode ended first: its ego left MetaDrive's path
                break
    finally:
        env.close()
    return rows


def plot(traces: dict[str, list[dict]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srpl_sumo.env.metadrive_obs import BLOCKS

    fig, axes = plt.subplots(len(traces), 2, figsize=(11, 3.0 * len(traces)), squeeze=False)
    for i, (scene, rows) in enumerate(traces.items()):
        steps = [r["step"] for r in rows]
        for b in BLOCKS:
            axes[i, 0].plot(steps, [r[f"{b}_same_pose"] for r in rows], label=b)
        axes[i, 0].plot(steps, [r["action_gap"] for r in rows], "k--", label="action (policy)")
        axes[i, 0].axhline(TOLERANCE, color="grey", lw=0.5)
        axes[i, 0].set_ylabel("largest difference\nat the same pose")
        axes[i, 0].set_title(scene, fontsize=8, loc="left")
        axes[i, 1].plot(steps, [r["pose_gap_m"] for r in rows], label="position m")
        axes[i, 1].plot(steps, [r["speed_gap_mps"] for r in rows], label="speed m/s")
        axes[i, 1].plot(steps, [r["heading_gap_rad"] for r in rows], label="heading rad")
        axes[i, 1].set_ylabel("gap to MetaDrive's ego\nunder its actions")
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("step")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def summarise(scene: str, rows: list[dict]) -> None:
    from srpl_sumo.env.metadrive_obs import BLOCKS

    end = rows[-1]
    print(f"{scene}: {len(rows)} steps compared; MetaDrive {'out of road' if end['md_out_of_road'] else 'ended'} "
          f"at step {end['step']}; largest gap under its actions {max(r['pose_gap_m'] for r in rows):.3f} m, "
          f"{max(r['speed_gap_mps'] for r in rows):.3f} m/s")
    for b, sl in BLOCKS.items():
        first = next((r for r in rows if r[f"{b}_same_pose"] > TOLERANCE + 1e-6), None)
        n = sum(r[f"{b}_same_pose"] > TOLERANCE + 1e-6 for r in rows)
        if first is None:
            print(f"  {b:<14} same pose: within {TOLERANCE} at every step")
            continue
        entries = [(i, a, m) for i, a, m in first["_differ"] if sl.start <= i < sl.stop]
        print(f"  {b:<14} same pose: over {TOLERANCE} at {n} of {len(rows)} steps, first step {first['step']} "
              f"(pose gap {first['pose_gap_m']:.3f} m): " +
              ", ".join(f"[{i}] here {a:.3f} MetaDrive {m:.3f}" for i, a, m in entries[:6]))


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from trace_common import stage, trace_parser

    ap = trace_parser(__doc__)
    ap.add_argument("--npz", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.side == "metadrive":
        record_metadrive(args.policy, args.scenarios[0], args.name, str(Path(args.out) / "weights.json"),
                         args.horizon, args.npz)
        return 0
    from md_transfer import _write_csv

    from srpl_sumo.env import ScenarioDrivingEnv
    from srpl_sumo.env.config import task_config

    staged = stage(args, "md_obs_trace")
    if staged is None:
        return 2
    peer, out, folder, written = staged
    env_vars = {**os.environ, "PYTHONPATH": str(ROOT)}
    traces: dict[str, list[dict]] = {}
    for w in written:
        scene = folder / w["file"]
        probe = ScenarioDrivingEnv(scenarios=[str(scene)], traffic="replay", cache_root=args.cache_root,
                                   config=task_config("metadrive"))
        probe.reset(seed=0, options={"scenario_index": 0})
        horizon = probe.prep.horizon_steps  # MetaDrive's episode gets the step budget of the same episode here
        probe.close()
        npz = out / f"{Path(w['file']).stem}_metadrive.npz"
        proc = subprocess.run([str(peer), __file__, "--side", "metadrive", "--policy", args.policy, "--scenarios",
                               str(folder), "--name", w["file"], "--horizon", str(horizon), "--out", str(out),
                               "--npz", str(npz)], capture_output=True, text=True, env=env_vars, check=False)
        if proc.returncode != 0:
            print(f"{w['file']}: MetaDrive failed: {proc.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            continue
        md = dict(np.load(npz))
        traces[w["file"]] = trace_here(args.policy, scene, md, args.cache_root)
        summarise(w["file"], traces[w["file"]])
    if not traces:
        return 1
    _write_csv(out / "trace.csv", [{"scene": s, **{k: v for k, v in r.items() if not k.startswith("_")}}
                                   for s, rows in traces.items() for r in rows])
    plot(traces, out / "trace.png")
    print(out / "trace.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
