"""`compare_metadrive.py transfer | learning`: policies and learners across SUMO (here) and MetaDrive 0.4.3.

transfer --policy FILE --scenarios PATH...: the scenes are exported (`srpl-sumo export`) once; the policy file
drives each, deterministically, here (`ScenarioDrivingEnv(task="metadrive")`) and in MetaDrive's ScenarioEnv
(`srpl_sumo.integrations.metadrive drive`, in the MetaDrive venv) with the same step budget. Per scene and
overall: success rate (SR), out-of-road rate (OOR), episode cost and route completion (RC) in both; one table
and a CSV.

learning --scenarios PATH... --seeds 0 1 --steps N: the same learner (`--algo`), scenes, seeds and budget here
and in MetaDrive (`srpl_sumo.integrations.metadrive train`); curves of return, RC, SR and cost per episode
overlaid in one plot (PNG), wall time and steps/s of both.

The MetaDrive venv needs torch and this package on its path: `--metadrive-python PATH` or SRPL_METADRIVE_PYTHON
(docs/export_transfer.md, "MetaDrive venv").
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
METRICS = ("success", "out_of_road", "cost", "route_completion", "reward", "length")
"""Per episode in both simulators, in the CSV (the table prints the first four)."""


def export_folder(paths: list[str], out: Path) -> list[dict]:
    from srpl_sumo.scenario.export import export_scenarios
    from srpl_sumo.scenario.io import iter_scenarios

    report = export_scenarios(iter_scenarios(paths), out, on_refusal=lambda line: print(f"refused: {line}"))
    return report.written


def metadrive_weights() -> dict:
    """ScenarioEnv config entries set to what task="metadrive" (rules="metadrive") uses."""
    from compare_metadrive import md_weights

    from srpl_sumo.env.config import task_config

    cfg = task_config("metadrive")
    return md_weights(cfg.metadrive, cfg.reward)


def peer_run(peer: Path, args: list[str], log: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    proc = subprocess.run([str(peer), "-m", "srpl_sumo.integrations.metadrive", *args], capture_output=True,
                          text=True, check=False, env=env)
    if log is not None:
        log.write_text(proc.stdout + "\n--- stderr ---\n" + proc.stderr)
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
    return proc


def drive_here(policy_path: str, folder: Path, written: list[dict], cache_root: str,
               task: str = "metadrive") -> tuple[dict, dict]:
    from srpl_sumo.algos.policy import load_policy
    from srpl_sumo.env import ScenarioDrivingEnv

    policy = load_policy(policy_path)
    env = ScenarioDrivingEnv(scenarios=[str(folder / w["file"]) for w in written], task=task,
                             sampling="sequential", cache_root=cache_root)
    if policy.obs_dim != env.observation_space.shape[0]:
        raise ValueError(f"{policy_path}: obs_dim {policy.obs_dim} != this env's {env.observation_space.shape[0]} "
                         f"({env.config.observation_layout})")
    rows, horizons = {}, {}
    try:
        for i, w in enumerate(written):
            obs, _ = env.reset(seed=0, options={"scenario_index": i})
            horizons[w["file"]] = int(env.prep.horizon_steps)
            while True:
                obs, _, term, trunc, info = env.step(policy.act(obs))
                if term or trunc:
                    break
            rows[w["file"]] = dict(info["episode_summary"])
    finally:
        env.close()
    return rows, horizons


def _mean(rows: list[dict], key: str) -> float:
    vals = [float(r[key]) for r in rows if r is not None and key in r]
    return float(np.mean(vals)) if vals else float("nan")


def cmd_transfer(args: argparse.Namespace, peer: Path) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = out / "scenes"
    written = export_folder(args.scenarios, folder)
    try:
        here, horizons = drive_here(args.policy, folder, written, args.cache_root, args.task)
    except (ValueError, RuntimeError) as e:  # the MetaDrive half still runs, with MetaDrive's own step budget
        print(f"here: {e}", file=sys.stderr)
        here, horizons = {}, {}
    (out / "horizons.json").write_text(json.dumps(horizons))
    (out / "weights.json").write_text(json.dumps(metadrive_weights()))
    proc = peer_run(peer, ["drive", "--policy", str(args.policy), "--data", str(folder), "--horizons",
                           str(out / "horizons.json"), "--weights", str(out / "weights.json")], out / "metadrive.log")
    md = {r["file"]: r for r in (json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{"))}
    table = []
    print(f"{'scene':<44} {'SR md':>5} {'SR':>4} {'OOR md':>6} {'OOR':>4} {'cost md':>7} {'cost':>6} "
          f"{'RC md':>6} {'RC':>6}")
    for w in written:
        h, m = here.get(w["file"]), md.get(w["file"])
        row = {"scene": w["file"], **{f"{k}_here": (h or {}).get(k) for k in METRICS},
               **{f"{k}_metadrive": (m or {}).get(k) for k in METRICS}}
        table.append(row)
        if m is None or h is None:
            print(f"{w['file'][:44]:<44} {'MetaDrive' if m is None else 'here'} gave no result")
            continue
        print(f"{w['file'][:44]:<44} {int(m['success']):5d} {int(h['success']):4d} {int(m['out_of_road']):6d} "
              f"{int(h['out_of_road']):4d} {m['cost']:7.2f} {h['cost']:6.2f} {m['route_completion']:6.3f} "
              f"{h['route_completion']:6.3f}")
    h_all, m_all = list(here.values()), list(md.values())
    overall = {"scene": f"overall ({len(m_all)} in MetaDrive, {len(h_all)} here)",
               **{f"{k}_here": _mean(h_all, k) for k in METRICS}, **{f"{k}_metadrive": _mean(m_all, k) for k in METRICS}}
    table.append(overall)
    print(f"{'overall':<44} {overall['success_metadrive']:5.2f} {overall['success_here']:4.2f} "
          f"{overall['out_of_road_metadrive']:6.2f} {overall['out_of_road_here']:4.2f} {overall['cost_metadrive']:7.2f} "
          f"{overall['cost_here']:6.2f} {overall['route_completion_metadrive']:6.3f} {overall['route_completion_here']:6.3f}")
    _write_csv(Path(args.csv) if args.csv else out / "transfer.csv", table)
    return 0 if len(md) == len(here) == len(written) else 1


def _write_csv(path: Path, rows: list[dict]) -> None:
    from srpl_sumo.utils.io import atomic_write

    def write(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)

    atomic_write(path, write)
    print(path)


def _train_here(files: list[str], seed: int, args: argparse.Namespace, run: Path) -> None:
    from srpl_sumo.algos import TrainConfig, train
    from srpl_sumo.algos.config import DRIVING_COST_LIMIT

    cfg = TrainConfig(algo=args.algo, env_kwargs={"scenarios": files, "task": args.task,
                                                  "cache_root": args.cache_root},
                      total_steps=args.steps, steps_per_epoch=args.steps_per_epoch, seed=seed, torch_threads=1,
                      cost_limit=DRIVING_COST_LIMIT, **({"hidden_sizes": tuple(args.hidden)} if args.hidden else {}))
    train(cfg, run, progress=False)


def _horizon(written: list[dict], task: str) -> int:
    """MetaDrive's episode cap in learning runs: the longest scene's steps x the task's horizon factor (the
    budget an episode has here), as ScenarioEnv without one never ends an episode whose ego stands still."""
    from srpl_sumo.env.config import task_config

    return int(max(w["steps"] for w in written) * task_config(task).horizon_factor)


def cmd_learning(args: argparse.Namespace, peer: Path) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = out / "scenes"
    written = export_folder(args.scenarios, folder)
    files = [str(folder / w["file"]) for w in written]
    (out / "weights.json").write_text(json.dumps(metadrive_weights()))
    for seed in args.seeds:
        _train_here(files, seed, args, out / f"here_s{seed}")
        extra = ["--hidden", *map(str, args.hidden)] if args.hidden else []
        extra += ["--horizon", str(_horizon(written, args.task))]
        peer_run(peer, ["train", "--data", str(folder), "--algo", args.algo, "--steps", str(args.steps),
                        "--steps-per-epoch", str(args.steps_per_epoch), "--seed", str(seed), "--weights",
                        str(out / "weights.json"), "--out", str(out / f"metadrive_s{seed}"), *extra],
                 out / f"metadrive_s{seed}.log")
    return summarise_learning(out, args.seeds)


CURVES = (("charts/episode_return", "return"), ("charts/episode_route_completion", "route completion"),
          ("charts/episode_success", "success rate"), ("costs/episode_cost", "cost per episode"))


def read_progress(run: Path) -> dict[str, np.ndarray]:
    with open(run / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    keys = ["env_steps", "time/elapsed_s"] + [k for k, _ in CURVES]
    return {k: np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows]) for k in keys}


LAST_EPOCHS = 5
TERMS = ("progress", "lateral", "heading", "steering", "clamp", "event", "terminal")
"""The reward terms both envs sum per episode (`charts/episode_sum_reward_*`: this env's rules, and the MetaDrive
bridge's reading of ScenarioEnv.reward_function); they add up to the return."""


def read_terms(run: Path) -> dict[str, float]:
    """Whole-run mean per episode of each reward term, and of the episode length; {} where the run has no terms
    (a MetaDrive run from before the bridge recorded them)."""
    with open(run / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for name in (*TERMS, "length"):
        key = f"charts/episode_{'length' if name == 'length' else 'sum_reward_' + name}"
        vals = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
        if vals:
            out[f"{name}, whole run"] = float(np.nanmean(vals))
    return out if len(out) == len(TERMS) + 1 else {}


def read_worker_cpu_s(run: Path) -> float:
    """The env workers' CPU seconds over the run (timing.csv), nan where the run has no timing file."""
    if not (run / "timing.csv").is_file():
        return float("nan")
    with open(run / "timing.csv", newline="") as f:
        return float(sum(float(r.get("time/worker_cpu_s") or 0.0) for r in csv.DictReader(f)))


def summarise_learning(out: Path, seeds: list[int]) -> int:
    """Curves overlaid in learning.png, final figures in learning.csv. Wall time is the trainer's own
    `time/elapsed_s`, which adds up over resumed runs (a rerun that only resumes would time nothing)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CURVES), figsize=(4.2 * len(CURVES), 3.4))
    print(f"{'sim':<10} {'seed':>4} {'steps':>7} {'wall s':>8} {'steps/s':>8} {'final R':>8} {'final RC':>8} "
          f"{'final SR':>8} {'final cost':>10}")
    rows = []
    for sim, colour in (("here", "tab:blue"), ("metadrive", "tab:orange")):
        for seed in seeds:
            run = out / f"{sim}_s{seed}"
            if not (run / "progress.csv").is_file():
                print(f"{sim:<10} {seed:>4} no progress.csv in {run}")
                continue
            p = read_progress(run)
            for ax, (key, label) in zip(axes, CURVES):
                ax.plot(p["env_steps"], p[key], color=colour, alpha=0.8, label=f"{sim} seed {seed}")
                ax.set_title(label)
                ax.set_xlabel("env steps")
            steps, wall_s = float(p["env_steps"][-1]), float(p["time/elapsed_s"][-1])
            final = {label: float(p[key][-1]) for key, label in CURVES}
            # one epoch's figures are noisy: the mean of the last LAST_EPOCHS epochs and of the whole run beside them
            last = {f"{label}, last {LAST_EPOCHS}": float(np.nanmean(p[key][-LAST_EPOCHS:])) for key, label in CURVES}
            whole = {f"{label}, whole run": float(np.nanmean(p[key])) for key, label in CURVES}
            worker_cpu_s = read_worker_cpu_s(run)
            terms = read_terms(run)
            rows.append({"sim": sim, "seed": seed, "steps": steps, "wall_s": wall_s, "steps_per_s": steps / wall_s,
                         "env_cpu_ms_per_step": 1e3 * worker_cpu_s / steps, **final, **last, **whole, **terms})
            print(f"{sim:<10} {seed:>4} {steps:7.0f} {wall_s:8.1f} {steps / wall_s:8.1f} {final['return']:8.2f} "
                  f"{final['route completion']:8.3f} {final['success rate']:8.2f} {final['cost per episode']:10.2f}"
                  f"   last {LAST_EPOCHS}: R {last[f'return, last {LAST_EPOCHS}']:.2f} RC "
                  f"{last[f'route completion, last {LAST_EPOCHS}']:.3f}; whole run: R "
                  f"{whole['return, whole run']:.2f} cost {whole['cost per episode, whole run']:.2f}; env CPU "
                  f"{1e3 * worker_cpu_s / steps:.2f} ms/step")
            if terms:
                print(f"{'':<15} reward terms per episode, whole run: " +
                      ", ".join(f"{k.split(',')[0]} {v:.2f}" for k, v in terms.items()))
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "learning.png", dpi=120)
    print(out / "learning.png")
    if rows:
        _write_csv(out / "learning.csv", rows)
    return 0 if len(rows) == 2 * len(seeds) else 1


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="compare_metadrive.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("transfer", "learning"):
        p = sub.add_parser(name)
        p.add_argument("--scenarios", nargs="+", required=name == "transfer")
        p.add_argument("--metadrive-python", default=None)
        p.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
        p.add_argument("--out", default=None, help="results folder (default: a new temporary folder)")
        p.add_argument("--task", default="metadrive", help="task profile of the env here (srpl_sumo.env.config.TASKS)")
    t = sub.choices["transfer"]
    t.add_argument("--policy", required=True)
    t.add_argument("--csv", default=None)
    lr = sub.choices["learning"]
    lr.add_argument("--algo", default="ppo_lag")
    lr.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    lr.add_argument("--steps", type=int, default=3000)
    lr.add_argument("--steps-per-epoch", type=int, default=1000)
    lr.add_argument("--hidden", type=int, nargs="+", default=None)
    lr.add_argument("--plot-only", action="store_true",
                    help="only overlay the runs already in --out (here_sS, metadrive_sS for each seed), e.g. seeds "
                         "trained by separate processes into their own folders and linked into one")
    args = ap.parse_args(argv)
    if args.cmd == "learning" and args.plot_only:
        if not args.out:
            ap.error("--plot-only needs --out")
        return summarise_learning(Path(args.out), args.seeds)
    if args.cmd == "learning" and not args.scenarios:
        ap.error("learning: --scenarios is required (unless --plot-only)")
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.utils.peers import peer_python

    peer = peer_python("metadrive", args.metadrive_python)
    args.out = args.out or tempfile.mkdtemp(prefix=f"md_{args.cmd}_")
    return cmd_transfer(args, peer) if args.cmd == "transfer" else cmd_learning(args, peer)
