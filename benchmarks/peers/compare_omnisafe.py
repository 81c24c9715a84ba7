"""srpl-sumo's learners beside OmniSafe 0.5.0's, on the same small CMDP, same steps, same seeds.

    python benchmarks/peers/compare_omnisafe.py [--seeds 3] [--epochs 10] [--steps-per-epoch 500] [--jobs 2]
                                          [--omnisafe-python PATH] [--out reports/omnisafe_compare]

The CMDP is the toy hazard env (`srpl_sumo.algos.toy_env.ToyHazardEnv`), defined once: this project trains
on it through Gymnasium (`srpl_sumo/ToyHazard-v0`), OmniSafe through its CMDP registry
(`srpl_sumo.integrations.omnisafe`, `SRPLToyHazard-v0`). Both sides use their own defaults (this project's
are OmniSafe's yaml values) with the shared settings in `SHARED`. OmniSafe runs in its own venv
(benchmarks/peers/omnisafe_peer/setup.sh; its Python is `--omnisafe-python`, else $SRPL_OMNISAFE_PYTHON, else the
git-ignored .peers/omnisafe/venv) as a subprocess per run; runs are `--jobs` at a time, resumable (a run
whose curve.json exists is not run again). Then the one-update check (same weights, same batch, both
updates, parameters compared to 1e-5: benchmarks/peers/omnisafe_peer/one_update.py).

Prints, per algorithm and library, the final EpRet and EpCost as mean (std) over seeds, where a seed's final
value is the mean over its last 50 episodes (OmniSafe's Metrics/EpRet window of the last epoch; ours the
mean of the last epochs' episode means, 50 episodes in all), and a verdict: "within" when for
both metrics |mean_ours - mean_omnisafe| <= 2 * sqrt(std_ours^2 / n_ours + std_omnisafe^2 / n_omnisafe) (the
seed spread of the difference). Writes table.md, results.json, one_update.json and curves.png under --out.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from srpl_sumo.algos import ALGORITHMS, CONSTRAINED, TOY_ENV_ID
from srpl_sumo.utils.io import atomic_write_json, atomic_write_text
from srpl_sumo.utils.peers import peer_python

SHARED = {"hidden": [64, 64], "cost_limit": 2.5, "env_kwargs": {"hazard_prob": 0.5, "max_steps": 20}}
"""Settings both libraries get (the rest are each library's defaults): OmniSafe's default network size for
its small tasks; the toy env's greedy cost is ~10 per episode, so d = 2.5 binds."""
FINAL_EPISODES = 50
"""OmniSafe's window of Metrics/EpRet and Metrics/EpCost (and of its Jc)."""
LIBRARIES = ("srpl_sumo", "omnisafe")


def _ours(settings: dict, out: Path) -> None:
    """One srpl-sumo run (in this process: a worker subprocess of the driver)."""
    from srpl_sumo.algos import TrainConfig, train

    cfg = TrainConfig(algo=settings["name"], env_id=TOY_ENV_ID, env_kwargs=settings["env_kwargs"],
                      total_steps=settings["epochs"] * settings["steps_per_epoch"],
                      steps_per_epoch=settings["steps_per_epoch"], num_envs=1, seed=settings["seed"],
                      hidden_sizes=tuple(settings["hidden"]), cost_limit=settings["cost_limit"], checkpoint_every=1000)
    run = train(cfg, out / "run", progress=False)
    import csv

    with open(run / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    atomic_write_json(out / "curve.json", {"env_steps": [int(r["env_steps"]) for r in rows],
                                           "ep_ret": [float(r["charts/episode_return"]) for r in rows],
                                           "ep_cost": [float(r["costs/episode_cost"]) for r in rows]})


def _command(lib: str, settings: dict, out: Path, peer: Path) -> list[str]:
    if lib == "srpl_sumo":
        return [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(settings), str(out)]
    return [str(peer), str(ROOT / "benchmarks" / "peers" / "omnisafe_peer" / "run_omnisafe.py"),
            json.dumps({**settings, "algo": ALGORITHMS[settings["name"]].label}), str(out)]


def _run_all(jobs: list[tuple[str, dict, Path]], peer: Path, parallel: int) -> list[str]:
    """Run the missing jobs `parallel` at a time; prints progress with an ETA; returns failures."""
    todo = [j for j in jobs if not (j[2] / "curve.json").exists()]
    if parallel == 0:
        return []
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    print(f"{len(jobs) - len(todo)} of {len(jobs)} runs already done; running {len(todo)}, {parallel} at a time",
          flush=True)
    start, failures, done = time.perf_counter(), [], 0

    def one(job):
        lib, settings, out = job
        out.mkdir(parents=True, exist_ok=True)
        if (out / "curve.json").exists():  # finished meanwhile by another driver
            return job, 0
        with open(out / "log.txt", "w") as log:
            proc = subprocess.run(_command(lib, settings, out, peer), stdout=log, stderr=subprocess.STDOUT, env=env,
                                  cwd=ROOT, check=False)
        return job, proc.returncode

    with ThreadPoolExecutor(max_workers=parallel) as pool:
        for fut in as_completed([pool.submit(one, j) for j in todo]):
            (lib, settings, out), rc = fut.result()
            done += 1
            elapsed = time.perf_counter() - start
            eta = elapsed / done * (len(todo) - done)
            status = "ok" if rc == 0 else f"FAILED (rc {rc}, see {out / 'log.txt'})"
            print(f"[{done}/{len(todo)}] {lib} {settings['name']} seed {settings['seed']}: {status}; "
                  f"elapsed {elapsed / 60:.1f} min, ETA {eta / 60:.1f} min", flush=True)
            if rc != 0:
                failures.append(f"{lib} {settings['name']} seed {settings['seed']}")
    return failures


def _final(curve: dict, key: str, lib: str, episodes_per_epoch: int) -> float:
    if lib == "omnisafe":  # already the mean of the last FINAL_EPISODES episodes
        return curve[key][-1]
    return statistics.fmean(curve[key][-max(1, FINAL_EPISODES // episodes_per_epoch):])


def _mean_std(xs: list[float]) -> tuple[float, float]:
    return statistics.fmean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0)


def summarise(curves: dict, episodes_per_epoch: int) -> tuple[list[dict], str]:
    """Rows per algorithm and the Markdown table (n: the seeds each library finished)."""
    rows = []
    lines = ["| algorithm | library | seeds | EpRet mean (std) | EpCost mean (std) | verdict |",
             "|---|---|---|---|---|---|"]
    for name in CONSTRAINED:
        stats, off, n = {}, [], {}
        for lib in LIBRARIES:
            runs = curves.get((lib, name), [])
            n[lib] = len(runs)
            stats[lib] = {k: _mean_std([_final(c, k, lib, episodes_per_epoch) for c in runs]) if runs
                          else (math.nan, math.nan)
                          for k in ("ep_ret", "ep_cost")}
        for key, label in (("ep_ret", "EpRet"), ("ep_cost", "EpCost")):
            (ma, sa), (mb, sb) = stats["srpl_sumo"][key], stats["omnisafe"][key]
            if not abs(ma - mb) <= 2.0 * math.sqrt(sa ** 2 / max(n["srpl_sumo"], 1) + sb ** 2 / max(n["omnisafe"], 1)):
                off.append(label)
        verdict = "within" if not off else "OUTSIDE on " + ", ".join(off)
        rows.append({"algo": name, "label": ALGORITHMS[name].label, "stats": stats, "verdict": verdict})
        for lib in LIBRARIES:
            (mr, sr), (mc, sc) = stats[lib]["ep_ret"], stats[lib]["ep_cost"]
            lines.append(f"| {ALGORITHMS[name].label} | {lib} | {n[lib]} | {mr:.2f} ({sr:.2f}) | {mc:.2f} ({sc:.2f}) | "
                         f"{verdict if lib == 'omnisafe' else ''} |")
    return rows, "\n".join(lines)


def plot(curves: dict, path: Path, cost_limit: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, len(CONSTRAINED), figsize=(3.2 * len(CONSTRAINED), 5.5), sharex=True)
    for j, name in enumerate(CONSTRAINED):
        for lib, colour in zip(LIBRARIES, ("tab:blue", "tab:orange")):
            runs = curves.get((lib, name), [])
            if not runs:
                continue
            n = min(len(c["env_steps"]) for c in runs)
            x = np.asarray(runs[0]["env_steps"][:n])
            for i, key in enumerate(("ep_ret", "ep_cost")):
                y = np.array([c[key][:n] for c in runs])
                axes[i, j].plot(x, y.mean(0), color=colour, label=lib)
                axes[i, j].fill_between(x, y.mean(0) - y.std(0), y.mean(0) + y.std(0), color=colour, alpha=0.2)
        axes[0, j].set_title(ALGORITHMS[name].label)
        axes[1, j].axhline(cost_limit, color="k", lw=0.8, ls="--")
        axes[1, j].set_xlabel("env steps")
    axes[0, 0].set_ylabel("EpRet")
    axes[1, 0].set_ylabel("EpCost")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def _one_update(peer: Path, out: Path) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    path = out / "one_update.json"
    if not path.exists():
        subprocess.run([str(peer), str(ROOT / "benchmarks" / "peers" / "omnisafe_peer" / "one_update.py"),
                        "--out", str(path)], env=env, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return json.loads(path.read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--steps-per-epoch", type=int, default=500, help="a multiple of the 20-step episode")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (0: only summarise the runs already done)")
    p.add_argument("--reverse", action="store_true", help="take the runs in reverse order (a second driver)")
    p.add_argument("--omnisafe-python", metavar="PATH", default=None,
                   help="the OmniSafe venv's python (default: $SRPL_OMNISAFE_PYTHON, else .peers/omnisafe/venv)")
    p.add_argument("--out", type=Path, default=ROOT / "reports" / "omnisafe_compare")
    p.add_argument("--worker", nargs=2, metavar=("SETTINGS", "OUT"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        _ours(json.loads(args.worker[0]), Path(args.worker[1]))
        return 0
    try:
        args.peer = peer_python("omnisafe", args.omnisafe_python)
    except FileNotFoundError as exc:
        print(f"compare_omnisafe: {exc} (benchmarks/peers/omnisafe_peer/setup.sh builds it)", file=sys.stderr)
        return 2
    base = {**SHARED, "epochs": args.epochs, "steps_per_epoch": args.steps_per_epoch}
    tag = f"e{args.epochs}x{args.steps_per_epoch}"
    jobs = [(lib, {**base, "name": name, "seed": seed}, args.out / "runs" / tag / lib / name / f"seed{seed}")
            for seed in range(args.seeds) for name in CONSTRAINED for lib in LIBRARIES]
    failures = _run_all(jobs[::-1] if args.reverse else jobs, args.peer, args.jobs)
    curves: dict = {}
    for lib, settings, out in jobs:
        if (out / "curve.json").exists():
            curves.setdefault((lib, settings["name"]), []).append(json.loads((out / "curve.json").read_text()))
    episodes_per_epoch = args.steps_per_epoch // SHARED["env_kwargs"]["max_steps"]
    rows, table = summarise(curves, episodes_per_epoch)
    checks = _one_update(args.peer, args.out)
    check_lines = ["| algorithm | Jc | CPO direction | CPO case | max abs param diff | actor moved | |",
                   "|---|---|---|---|---|---|---|"]
    for c in checks:
        case = "" if c["cpo_case"] is None else int(c["cpo_case"])
        check_lines.append(f"| {c['omnisafe']} | {c['jc']:.3f} | {c['direction'] or ''} | {case} | "
                           f"{c['max_abs_diff']:.1e} | {c['actor_moved']:.1e} | "
                           f"{'match' if c['match'] else 'differs'} |")
    header = (f"OmniSafe 0.5.0 vs srpl-sumo on {TOY_ENV_ID} (hazard 0.5, 20 steps), {args.seeds} seeds, "
              f"{args.epochs} epochs x {args.steps_per_epoch} steps, hidden {SHARED['hidden']}, "
              f"d = {SHARED['cost_limit']}; final = mean of the last {FINAL_EPISODES} episodes; "
              "OmniSafe's curves are its 50-episode windows")
    text = "\n\n".join([header, table, "One update from the same weights and batch (tolerance 1e-5):",
                        "\n".join(check_lines)])
    if failures:
        text += "\n\nFailed runs: " + "; ".join(failures)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "table.md", text + "\n")
    atomic_write_json(args.out / "results.json", {"settings": base, "rows": rows, "one_update": checks})
    plot(curves, args.out / "curves.png", SHARED["cost_limit"])
    print(text)
    print(f"\nwritten: {args.out / 'table.md'}, {args.out / 'curves.png'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
