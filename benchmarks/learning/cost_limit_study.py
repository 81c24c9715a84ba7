"""At which cost limit d does the constraint bind on real WOMD: PPOLag and CPO at several d, an unconstrained reference.

    python benchmarks/learning/cost_limit_study.py --grid ppo_lag:0.5,1,2,3 cpo:0.5,1,2,3 ppo:- \
        [--seeds 0] [--steps 1200000] [--out runs/cost_limit]
    python benchmarks/learning/cost_limit_study.py --report-only --out runs/cost_limit

`--grid ALGO:D1,D2,...` names the runs (`ALGO:-`: an unconstrained learner, its d not used). Every run trains on the
training side of the real split (`scene_split("shared:womd", 0.2, 0)`, as `run_matrix.py --preset real`) with the
real preset's settings (MetaDrive rules, paper task, reactive traffic, [512, 256, 128], 20,000-step epochs, 2 envs),
then its final deterministic policy drives the 19 validation scenes and, zero-shot, the nuScenes scenes. Runs live
in `OUT/runs/<algo>-d<d>/seed<k>/` (bench_learning.py's layout): rerun to resume; several invocations with other
grids or seeds may share one OUT (each report covers every run found there, finished or not).

Per run the report gives: training SR and cost over the second half and over the last 3 epochs (`final`, Table I's
training-cost window), training cost against d, whether the constraint bound (PPOLag and
the other Lagrangian learners: the multiplier above 0 in every epoch of the second half; CPO: the share of epochs
whose step was the cost-only recovery step or a projected one with nu > 0), validation SR / OOR / cost / RC,
nuScenes SR / cost, and validation over training cost. Plots: validation SR against validation cost (one point per
run) and the multiplier (CPO: nu) over training.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import bench_learning as bl

from srpl_sumo.algos.registry import ALGORITHMS
from srpl_sumo.algos.train_cost import last_epochs_mean
from srpl_sumo.report.tables import render_frame_markdown as markdown
from srpl_sumo.utils.io import atomic_write_text

UNCONSTRAINED_D = 1e9
"""The d written into an unconstrained run's config (PPO reads no cost limit; the value only names the run)."""
SECOND_HALF = 0.5


def parse_grid(items: list[str]) -> list[tuple[str, float | None]]:
    """`ALGO:D1,D2` -> [(algo, d), ...]; `ALGO:-` -> [(algo, None)] (unconstrained)."""
    out = []
    for item in items:
        algo, _, limits = item.partition(":")
        if algo not in ALGORITHMS:
            raise SystemExit(f"--grid: {item}: unknown algorithm {algo!r} (one of {sorted(ALGORITHMS)})")
        if limits in ("", "-"):
            out.append((algo, None))
            continue
        for text in limits.split(","):
            try:
                d = float(text)
            except ValueError:
                raise SystemExit(f"--grid: {item}: cost limit {text!r} is not a number") from None
            if not d >= 0:
                raise SystemExit(f"--grid: {item}: cost limit must be >= 0, got {text}")
            out.append((algo, d))
    return list(dict.fromkeys(out))


def run_name(algo: str, d: float | None, tag: str = "") -> str:
    return (f"{algo}-d{d:g}" if d is not None else f"{algo}-unconstrained") + (f"-{tag}" if tag else "")


def training_summary(progress: Path, d: float | None) -> dict:
    """Second-half figures of one run's progress.csv."""
    df = pd.read_csv(progress)
    half = df[df["env_steps"] > df["env_steps"].max() * SECOND_HALF] if len(df) > 1 else df
    out = {"steps": int(df["env_steps"].max()), "epochs": len(df),
           "train SR": float(half["charts/episode_success"].mean()),
           "train cost": float(half["costs/episode_cost"].mean())}
    for key, column in (("final train SR", "charts/episode_success"), ("final train cost", "costs/episode_cost")):
        final = last_epochs_mean(progress, column)  # where the run ended: Table I's training-cost window
        out[key] = final["mean"] if final else float("nan")
    if "charts/kl" in df:  # a learner's step size: P3O's runaway showed here first (docs/real_womd.md)
        out["median KL"], out["max KL"] = float(df["charts/kl"].median()), float(df["charts/kl"].max())
    if d is not None:
        out["train cost / d"] = out["train cost"] / d if d > 0 else float("nan")
    if "charts/cpo_case" in df:  # CPO: recovery (case 0) or projected with nu > 0 binds
        case, nu = half["charts/cpo_case"], half.get("charts/nu", pd.Series(0.0, index=half.index))
        out["bound share"] = float(((case == 0) | ((case.isin([1, 2])) & (nu > 0))).mean())
        out["recovery share"] = float((case == 0).mean())
        out["final multiplier"] = float(df["charts/nu"].iloc[-1]) if "charts/nu" in df else float("nan")
    elif "charts/lambda" in df:
        out["bound share"] = float((half["charts/lambda"] > 0).mean())
        out["final multiplier"] = float(df["charts/lambda"].iloc[-1])
    return out


def eval_summary(path: Path) -> dict:
    df = pd.read_csv(path, keep_default_na=False, na_values=[""])
    return {k: float(pd.to_numeric(df[c], errors="coerce").mean()) for k, c in bl.METRICS.items()}


def collect(out: Path) -> pd.DataFrame:
    """One row per run found under OUT/runs (its config.json says algo, d and seed)."""
    rows = []
    for cfg_path in sorted(out.glob("runs/*/seed*/config.json")):
        run_dir = cfg_path.parent
        cfg = json.loads(cfg_path.read_text())
        algo, seed = cfg["algo"], int(cfg["seed"])
        d = None if "-unconstrained" in run_dir.parent.name else float(cfg["cost_limit"])
        tag = run_dir.parent.name.split("-", 2)[2] if run_dir.parent.name.count("-") >= 2 else ""
        row: dict = {"algo": algo, "d": "none" if d is None else f"{d:g}", "variant": tag, "seed": seed,
                     "finished": (run_dir / "final.pt").exists()}
        if (run_dir / "progress.csv").exists():
            row.update(training_summary(run_dir / "progress.csv", d))
        for split, short in (("heldout", "val"), ("nuscenes", "nuScenes")):
            if (run_dir / f"eval_{split}.csv").exists():
                e = eval_summary(run_dir / f"eval_{split}.csv")
                keys = ("SR", "OOR", "Cost", "RC") if split == "heldout" else ("SR", "Cost")
                row.update({f"{short} {k}": e[k] for k in keys})
        if "val Cost" in row and row.get("train cost"):
            row["val / train cost"] = row["val Cost"] / row["train cost"] if row["train cost"] > 0 else float("nan")
        row["run_dir"] = str(run_dir)
        rows.append(row)
    return pd.DataFrame(rows)


def plot(table: pd.DataFrame, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srpl_sumo.report.plots import save_figure

    paths: list[Path] = []
    done = table.dropna(subset=["val SR", "val Cost"]) if "val SR" in table else table.iloc[:0]
    if len(done):
        fig, ax = plt.subplots(figsize=(5.2, 4.0))
        for algo, g in done.groupby("algo"):
            ax.scatter(g["val Cost"], g["val SR"], label=algo)
            for _, r in g.iterrows():
                ax.annotate(f"d={r['d']} {r['variant']} s{r['seed']}".replace("  ", " "), (r["val Cost"], r["val SR"]), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel("validation cost per episode")
        ax.set_ylabel("validation SR")
        ax.set_title("cost limit study, real WOMD validation")
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths += save_figure(fig, out / "sr_vs_cost")
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for _, r in table.iterrows():
        prog = Path(r["run_dir"]) / "progress.csv"
        if not prog.exists():
            continue
        df = pd.read_csv(prog)
        col = "charts/nu" if "charts/cpo_case" in df else "charts/lambda"
        label = f"{r['algo']} d={r['d']} {r['variant']} s{r['seed']}".replace("  ", " ")
        if col in df:
            axes[0].plot(df["env_steps"], df[col], label=label)
        line, = axes[1].plot(df["env_steps"], df["costs/episode_cost"].rolling(3, min_periods=1).mean(), label=label)
        if r["d"] != "none":
            axes[1].axhline(float(r["d"]), color=line.get_color(), ls=":", lw=0.8)
    axes[0].set_title("multiplier over training (PPOLag: lambda; CPO: nu)")
    axes[1].set_title("training episode cost (dotted: d)")
    for ax in axes:
        ax.set_xlabel("environment steps")
        ax.legend(fontsize=6)
    fig.tight_layout()
    paths += save_figure(fig, out / "multiplier")
    return paths


def report(out: Path) -> str:
    table = collect(out)
    if not len(table):
        return "no runs yet\n"
    shown = table.drop(columns=["run_dir"]).sort_values(["algo", "d", "variant", "seed"])
    text = (f"# Cost-limit study ({out})\n\nSecond half of training for the training figures; validation = the real "
            f"split's 19 WOMD scenes, nuScenes zero-shot; deterministic final policies.\n\n"
            + markdown(shown.set_index(["algo", "d", "variant", "seed"]), ".2f") + "\n")
    atomic_write_text(out / "cost_limit.md", text)
    atomic_write_text(out / "cost_limit.csv", shown.to_csv(index=False))
    plots = plot(table, out)
    return text + "\nwrote " + " ".join(str(p) for p in [out / "cost_limit.md", *plots]) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--grid", nargs="+", default=["ppo_lag:0.5,1,2,3", "cpo:0.5,1,2,3", "ppo:-"],
                   help="ALGO:D1,D2,... (ALGO:- for an unconstrained learner)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--steps", type=int, default=1_200_000)
    p.add_argument("--steps-per-epoch", type=int, default=20_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--hidden", type=int, nargs="+", default=[512, 256, 128])
    p.add_argument("--algo-config", type=json.loads, default=None,
                   help="JSON of algorithm-config overrides for every run (e.g. '{\"form\": \"published\"}')")
    p.add_argument("--cost", default=None, help="the env's cost (DrivingConfig.cost; default: the study's)")
    p.add_argument("--tag", default="", help="a name for these runs' variant (their folder ends -TAG)")
    p.add_argument("--out", type=Path, default=Path("runs/cost_limit"))
    p.add_argument("--no-eval", action="store_true")
    p.add_argument("--report-only", action="store_true", help="write the table and plots from the runs found")
    args = p.parse_args(argv)
    if args.report_only:
        print(report(args.out))
        return 0

    from srpl_sumo.harness.scene_split import scene_split

    cache = Path("sumo_nets") / "scene_keys.json"
    split = scene_split("shared:womd", 0.2, 0, cache=cache)
    nuscenes = scene_split("shared:nuscenes", 1.0, 0, cache=cache)
    print(split.summary(), "| nuScenes", nuscenes.summary(), flush=True)
    ns = argparse.Namespace(task="paper", traffic="reactive", rules="metadrive", steps=args.steps,
                            steps_per_epoch=args.steps_per_epoch, workers=args.workers, torch_threads=1,
                            cost_limit=0.0, hidden=args.hidden)
    runs = []
    for seed in args.seeds:
        for algo, d in parse_grid(args.grid):
            ns.cost_limit = UNCONSTRAINED_D if d is None else d
            env = {"scenarios": list(split.train), **({"cost": args.cost} if args.cost else {})}
            cfg = bl.make_config(bl.Agent(algo, False), seed, env, ns)
            if args.algo_config:
                cfg = dataclasses.replace(cfg, algo_config=args.algo_config)
            run_dir = args.out / "runs" / run_name(algo, d, args.tag) / f"seed{seed}"
            runs.append((bl.Agent(algo, False), seed, cfg, run_dir))
    print(f"cost_limit_study: {len(runs)} runs x {args.steps} steps -> {args.out}", flush=True)
    for i, run in enumerate(runs):  # train then judge each run, so a partial session reports every finished one
        print(f"== run {i + 1}/{len(runs)}: {run[3]}", flush=True)
        bl.train_all([run])
        if not args.no_eval:
            bl.evaluate_all([run], {"heldout": list(split.val), "nuscenes": list(nuscenes.val)}, "reactive",
                            "metadrive", "paper")
        report(args.out)
    print(report(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
