"""One policy's episode step by step in MetaDrive and here, with and without `vehicle_contact`.

    SRPL_METADRIVE_PYTHON=PATH python benchmarks/peers/md_contact_trace.py --policy FILE --scenarios SCENE... --out DIR

The scenes are exported (`srpl-sumo export`) once; each is driven deterministically by the policy file in
MetaDrive 0.4.3 (its venv, a subprocess with an argument list) and here under task="metadrive" with
`vehicle_contact` on and off. Per step: speed, route completion, cost and whether the ego touches a vehicle,
in `trace.csv`; `trace.png` plots route completion and speed against the step, contact steps marked. It shows
what the contact model is for: in MetaDrive a replayed car that reaches a stopped ego shoves it along.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MAX_STEPS = 400


def trace_here(policy_path: str, scene: Path, contact: bool, cache_root: str) -> tuple[list[dict], int]:
    """The episode's rows and its step budget here (the horizon MetaDrive's episode gets)."""
    from srpl_sumo.algos.policy import load_policy
    from srpl_sumo.env import ScenarioDrivingEnv
    from srpl_sumo.env.config import task_config

    policy = load_policy(policy_path)
    env = ScenarioDrivingEnv(scenarios=[str(scene)], traffic="replay", cache_root=cache_root,
                             config=task_config("metadrive", vehicle_contact=contact))
    obs, _ = env.reset(seed=0, options={"scenario_index": 0})
    horizon = env.prep.horizon_steps
    rows = []
    for t in range(MAX_STEPS):
        obs, _, term, trunc, info = env.step(policy.act(obs))
        rows.append({"step": t, "speed_mps": env.ego.state.speed_mps, "route_completion": info["route_completion"],
                     "cost": info["cost"], "crash_vehicle": bool(info["crash_vehicle"])})
        if term or trunc:
            break
    env.close()
    return rows, horizon


def trace_metadrive(policy_path: str, folder: str, name: str, weights: str, horizon: int) -> list[dict]:
    """Runs in the MetaDrive venv (`--side metadrive`)."""
    from srpl_sumo.algos.policy import load_policy
    from srpl_sumo.integrations.metadrive import MetaDriveScenarioEnv
    from srpl_sumo.scenario.safe_pickle import restricted_load

    policy = load_policy(policy_path)
    names = list(restricted_load(Path(folder) / "dataset_summary.pkl"))
    env = MetaDriveScenarioEnv(folder, weights=json.loads(Path(weights).read_text()))
    obs, _ = env.reset(options={"scenario_index": names.index(name), "max_steps": horizon})
    rows = []
    for t in range(MAX_STEPS):
        obs, _, term, trunc, info = env.step(policy.act(obs))
        rows.append({"step": t, "speed_mps": float(np.hypot(*env.md.agent.velocity)),
                     "route_completion": float(info["route_completion"]),
                     "cost": float(info["cost"]), "crash_vehicle": bool(info.get("crash_vehicle"))})
        if term or trunc:
            break
    env.close()
    return rows


def plot(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = sorted({r["scene"] for r in rows})
    fig, axes = plt.subplots(len(scenes), 2, figsize=(11, 3.0 * len(scenes)), squeeze=False)
    colours = {"metadrive": "tab:orange", "here, contact": "tab:blue", "here, no contact": "tab:gray"}
    for i, scene in enumerate(scenes):
        for sim, colour in colours.items():
            run = [r for r in rows if r["scene"] == scene and r["sim"] == sim]
            if not run:
                continue
            steps = np.array([r["step"] for r in run])
            touch = np.array([r["crash_vehicle"] for r in run])
            for ax, key in zip(axes[i], ("route_completion", "speed_mps")):
                y = np.array([r[key] for r in run])
                ax.plot(steps, y, color=colour, label=sim)
                ax.scatter(steps[touch], y[touch], color=colour, s=8)
                ax.set_ylabel(key.replace("_", " "))
        axes[i, 0].set_title(scene, fontsize=8, loc="left")
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("step (dots: touching a vehicle)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from trace_common import stage, trace_parser

    ap = trace_parser(__doc__)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.side == "metadrive":
        rows = trace_metadrive(args.policy, args.scenarios[0], args.name, str(Path(args.out) / "weights.json"),
                               args.horizon)
        print(json.dumps(rows))
        return 0
    from md_transfer import _write_csv

    staged = stage(args, "md_contact_trace")
    if staged is None:
        return 2
    peer, out, folder, written = staged
    rows = []
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for w in written:
        scene = folder / w["file"]
        for contact in (True, False):
            here, horizon = trace_here(args.policy, scene, contact, args.cache_root)
            rows += [{"scene": w["file"], "sim": f"here, {'contact' if contact else 'no contact'}", **r} for r in here]
        proc = subprocess.run([str(peer), __file__, "--side", "metadrive", "--policy", args.policy, "--scenarios",
                               str(folder), "--name", w["file"], "--horizon", str(horizon), "--out", str(out)],
                              capture_output=True, text=True, env=env, check=False)
        if proc.returncode != 0:
            print(f"{w['file']}: MetaDrive failed: {proc.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            continue
        rows += [{"scene": w["file"], "sim": "metadrive", **r} for r in json.loads(proc.stdout.splitlines()[-1])]
    print(f"{'scene':<44} {'sim':<18} {'steps':>5} {'final RC':>8} {'cost':>6} {'touching':>8}")
    for w in written:
        for sim in ("metadrive", "here, contact", "here, no contact"):
            run = [r for r in rows if r["scene"] == w["file"] and r["sim"] == sim]
            if run:
                print(f"{w['file'][:44]:<44} {sim:<18} {len(run):5d} {run[-1]['route_completion']:8.3f} "
                      f"{sum(r['cost'] for r in run):6.1f} {sum(r['crash_vehicle'] for r in run):8d}")
    if rows:
        _write_csv(out / "trace.csv", rows)
        plot(rows, out / "trace.png")
        print(out / "trace.png")
    return 0 if rows else 1


if __name__ == "__main__":
    raise SystemExit(main())
