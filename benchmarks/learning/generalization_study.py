"""Training data that generalizes (issue 43): which scenes, how many, every logged vehicle a task.

    python benchmarks/learning/generalization_study.py [--plan] [--points real35 real70 ...] [--seeds 0 1]
        [--steps 1200000] [--agents ppo_lag [s-ppo_lag]] [--cost-limit 1] [--val-egos K] [--data-jobs 2]
        [--out reports/generalization]

PPOLag (S-PPOLag with `--agents ppo_lag s-ppo_lag`) under the real preset's settings (`harness.spec._real`:
1.2M steps of 20,000 per epoch, [512, 256, 128], 2 workers, MetaDrive's rules, the paper task, reactive traffic,
the driving cost limit), everything but the training data held fixed. Points (`POINTS`): real WOMD at three sizes
(35, 70 = the split's training side, all = that plus `shared:womd_more`, no scene of which overlaps a validation
fingerprint), real with every logged vehicle a task (`egos="all"`), synthetic WOMD-like at 100 / 1,000 / 5,000,
and real plus synthetic. Every agent is judged on the split's validation side (the SDC only: the study's protocol)
and zero-shot on nuScenes (`shared:nuscenes`); `--val-egos K` adds a table on the validation scenes' other logged
vehicles (K per scene). Writes OUT/generalization.md/.csv (SR / OOR / cost / RC per point, training cost and wall
time) and OUT/generalization.png/.pdf (validation SR and cost against the number of training tasks, one line per
kind of data).

Stages, each resumable: data (each point's tasks converted and screened: routable, on the map, into the
conversion cache, OUT/data/<point>.json with the seconds it took), training (`bench_learning.train_all`: runs
finished are skipped, unfinished ones resume from their checkpoints, progress with an ETA over all runs),
evaluation (`bench_learning.evaluate_all`: finished CSVs are kept). `--plan` prints the points, their training
tasks (screened where the data stage has run) and the budget, and stops.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import multiprocessing
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_learning import METRICS, evaluate_all, parse_agent, results_table, train_all

from srpl_sumo.algos.config import DRIVING_COST_LIMIT, TrainConfig
from srpl_sumo.harness.spec import REAL_STEPS
from srpl_sumo.utils.io import atomic_write_json, atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
SYNTHETIC_FLAVOUR, SYNTHETIC_SEED = "womd-like", 0
MIX_SHARE = 0.5


@dataclass(frozen=True)
class Point:
    """One training set of the study: its kind (one plot line), the real scenes, the egos switch, synthetic count."""

    name: str
    kind: str
    real: str = ""
    """'' (none), 'split35', 'split' (the split's training side) or 'all' (that plus shared:womd_more)."""
    egos: str = "sdc"
    synthetic: int = 0
    share: float | None = None
    """Share of episodes drawn from the synthetic scenes (None: every task equally likely)."""


def make_points(synthetic_sizes: list[int], mix_synthetic: int) -> dict[str, Point]:
    """The study's points (`--points` picks a subset; `--synthetic-sizes` and `--mix-synthetic` size them)."""
    real = [Point("real35", "real WOMD (SDC)", "split35"), Point("real70", "real WOMD (SDC)", "split"),
            Point("realall", "real WOMD (SDC)", "all"), Point("egos70", "real WOMD, all egos", "split", "all"),
            Point("egosall", "real WOMD, all egos", "all", "all")]
    syn = [Point(f"syn{n}", "synthetic WOMD-like", synthetic=n) for n in synthetic_sizes]
    mix = [Point(f"mix70_{mix_synthetic}", f"real (SDC) + synthetic, {MIX_SHARE:.0%} synthetic episodes", "split",
                 synthetic=mix_synthetic, share=MIX_SHARE)]
    return {p.name: p for p in real + syn + mix}


POINT_NAMES = ("real35", "real70", "realall", "egos70", "egosall", "synN (each --synthetic-sizes)",
               "mix70_N (--mix-synthetic)")


def real_scenes(args: argparse.Namespace) -> dict[str, list[str]]:
    """The split (`harness.scene_split`, the real presets' seed and fraction) and the training-only additions."""
    from srpl_sumo.harness.scene_split import scene_split, train_only

    cache = Path(args.cache) / "scene_keys.json"
    split = scene_split("shared:womd", 0.2, 0, cache=cache)
    more, dropped = train_only(["shared:womd_more"], split.val, cache=cache)
    for reason in dropped.values():
        print(f"shared:womd_more: dropped {reason}")
    nus = scene_split("shared:nuscenes", 1.0, 0, cache=cache)
    return {"train": list(split.train), "val": list(split.val), "more": more, "nuscenes": list(nus.val),
            "split_hash": [split.split_hash]}


def candidates(point: Point, scenes: dict[str, list[str]], limit: int | None = None) -> tuple[list[str], list[str]]:
    """A point's training tasks before the routing screen (FILE, FILE@TRACK or `synthetic:FLAVOUR:SEED:INDEX`),
    and the files refused (no moving vehicle), one line each. `limit`: only the first real files (smoke runs)."""
    from srpl_sumo.scenario.tasks import expand_egos

    files = {"": [], "split35": scenes["train"][:35], "split": scenes["train"],
             "all": scenes["train"] + scenes["more"]}[point.real][:limit]
    tasks, refused = expand_egos(files, point.egos)
    tasks += [f"synthetic:{SYNTHETIC_FLAVOUR}:{SYNTHETIC_SEED}:{i}" for i in range(point.synthetic)]
    return tasks, refused


def _prepare_one(job: tuple[str, str, str]) -> dict:
    """Screen one task (convert into the cache); a generated scene is written under OUT/data/synthetic first."""
    name, cache, folder = job
    from srpl_sumo.net.screening import screen_scenario
    from srpl_sumo.scenario import load_task, write_scenarionet

    t0 = time.perf_counter()
    path = name
    try:
        if name.startswith("synthetic:"):
            from srpl_sumo.scenario.synthetic import generate_scenario

            _, flavour, seed, index = name.split(":")
            path = str(Path(folder) / f"{flavour}-s{seed}-{int(index):05d}.pkl")
            if not Path(path).is_file():
                write_scenarionet(generate_scenario(flavour, int(seed), index=int(index)), path)
        reason = screen_scenario(load_task(path), cache)
    except Exception as exc:  # noqa: BLE001  (one task the readers or converter refuse; the set goes on)
        reason = " ".join(f"{name}: {type(exc).__name__}: {exc}".split())
    return {"task": path, "reason": reason, "s": time.perf_counter() - t0}


def prepare_point(point: Point, scenes: dict[str, list[str]], args: argparse.Namespace) -> dict:
    """OUT/data/<point>.json: the screened tasks, the refused ones with their reasons, the wall time (kept)."""
    path = args.out / "data" / f"{point.name}.json"
    if path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    names, refused = candidates(point, scenes, args.limit_real)
    folder = args.out / "data" / "synthetic"
    folder.mkdir(parents=True, exist_ok=True)
    jobs = [(n, str(Path(args.cache).resolve()), str(folder)) for n in names]
    rows, t0 = [], time.perf_counter()
    pool = cf.ProcessPoolExecutor(args.data_jobs, mp_context=multiprocessing.get_context("spawn")) \
        if args.data_jobs > 1 else None
    try:
        for k, row in enumerate(pool.map(_prepare_one, jobs, chunksize=1) if pool else map(_prepare_one, jobs)):
            rows.append(row)
            if (k + 1) % 20 == 0 or k + 1 == len(jobs):
                rate = (k + 1) / max(time.perf_counter() - t0, 1e-9)
                print(f"  data {point.name}: {k + 1}/{len(jobs)} tasks, ETA {(len(jobs) - k - 1) / rate / 60:.1f} min",
                      flush=True)
    finally:
        if pool:
            pool.shutdown()
    kept = [r["task"] for r in rows if r["reason"] is None]
    weights = None
    if point.share is not None and point.synthetic:
        syn = [t for t in kept if t.startswith(str(folder))]
        real = [t for t in kept if t not in syn]
        weights = [(1 - point.share) / len(real) if t in real else point.share / len(syn) for t in kept]
    record = {"point": point.name, "kind": point.kind, "egos": point.egos, "tasks": kept, "weights": weights,
              "candidates": len(names), "refused": refused + [r["reason"] for r in rows if r["reason"]],
              "wall_s": time.perf_counter() - t0, "jobs": args.data_jobs}
    atomic_write_json(path, record)
    return record


def point_env(data: dict, args: argparse.Namespace) -> dict:
    """The env keywords of a point's training runs (recorded in each run's config.json)."""
    env = {"scenarios": data["tasks"], "cache_root": str(Path(args.cache).resolve())}
    if data["egos"] != "sdc":
        env["egos"] = data["egos"]
    if data["weights"]:
        env["sampling_weights"] = data["weights"]
    if args.train_corruption:
        env["corruption"] = args.train_corruption
    return env


def run_label(point: Point, args: argparse.Namespace) -> str:
    """The point's folder and row name: its own, or `NAME+corrupted-SPEC` when it trains under corruptions."""
    if not args.train_corruption:
        return point.name
    return f"{point.name}+corrupted-{re.sub(r'[^A-Za-z0-9.]+', '_', args.train_corruption).strip('_')}"


def bench_args(args: argparse.Namespace) -> argparse.Namespace:
    """What bench_learning.make_config reads, from this study's flags (the real preset's settings)."""
    return argparse.Namespace(task="paper", traffic="reactive", rules="metadrive", steps=args.steps,
                              steps_per_epoch=min(args.steps_per_epoch, args.steps), workers=args.workers,
                              cost_limit=args.cost_limit, torch_threads=1, hidden=args.hidden)


def make_runs(points: list[Point], data: dict[str, dict], args: argparse.Namespace) -> list[tuple]:
    """(point, (agent, seed, TrainConfig, run dir)) for every run, seed-major: a partial session has whole seeds."""
    from bench_learning import make_config

    agents, out = [parse_agent(a) for a in args.agents], []
    for seed in args.seeds:
        for p in points:
            for agent in agents:
                cfg: TrainConfig = make_config(agent, seed, point_env(data[p.name], args), bench_args(args))
                out.append((p, (agent, seed, cfg, args.out / "runs" / run_label(p, args) / agent.slug / f"seed{seed}")))
    return out


def run_row(point: Point, data: dict, agent, seeds: list[int], evals: dict, run_dirs: list[Path],
            label: str) -> dict:
    """One table row: the point, its tasks, the agent's metrics per split (mean over seeds), training cost, time."""
    from srpl_sumo.algos.train_cost import train_cost

    splits = sorted({k[2] for k in evals})
    table = results_table([agent], seeds, evals, splits)
    row = {"point": label, "kind": point.kind, "training tasks": len(data["tasks"]), "agent": agent.label,
           "seeds": sum((d / "final.pt").is_file() for d in run_dirs)}
    row.update(table.iloc[0].to_dict() if len(table) else {})
    costs = [c["mean"] for c in (train_cost(d / "progress.csv") for d in run_dirs) if c]
    row["train cost"] = f"{sum(costs) / len(costs):.2f}" if costs else ""
    walls = []
    for d in run_dirs:
        try:
            walls.append(float(pd.read_csv(d / "progress.csv")["time/elapsed_s"].iloc[-1]))
        except (OSError, KeyError, IndexError, ValueError):
            pass
    row["train wall h"] = f"{sum(walls) / len(walls) / 3600:.2f}" if walls else ""
    return row


def number(cell: object) -> float:
    """'0.84 (0.03)' -> 0.84 (the mean of a bench_learning table cell)."""
    try:
        return float(str(cell).split()[0])
    except (ValueError, IndexError):
        return float("nan")


def plot(table: pd.DataFrame, out: Path) -> list[Path]:
    """Validation SR and cost against training tasks, one line per kind of data (MetaDrive's generalization plot)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srpl_sumo.report.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.6))
    for (kind, agent), df in table.groupby(["kind", "agent"], sort=False):
        df = df.sort_values("training tasks")
        for ax, metric in zip(axes, ("SR", "Cost")):
            ax.plot(df["training tasks"], [number(v) for v in df[f"val {metric}"]], marker="o",
                    label=f"{kind} ({agent})")
    from matplotlib.ticker import FuncFormatter

    axes[0].set_ylim(-0.02, 1.02)
    for ax, title in zip(axes, ("validation SR (real WOMD, SDC)", "validation cost per episode")):
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x:g}"))
        ax.set_xlabel("training tasks")
        ax.set_title(title)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out / "generalization")


def print_plan(points: list[Point], scenes: dict[str, list[str]], args: argparse.Namespace) -> None:
    """Training tasks per point (screened where OUT/data holds the point, else before the routing screen)."""
    print(f"split {scenes['split_hash'][0]}: {len(scenes['train'])} training / {len(scenes['val'])} validation "
          f"scenes; shared:womd_more: {len(scenes['more'])} scenes for training; nuScenes: {len(scenes['nuscenes'])}")
    runs = len(points) * len(args.agents) * len(args.seeds)
    for p in points:
        done = args.out / "data" / f"{p.name}.json"
        if done.is_file():
            d = json.loads(done.read_text(encoding="utf-8"))
            what = f"{len(d['tasks'])} training tasks (screened; {d['candidates']} candidates, {d['wall_s']:.0f} s)"
        else:
            names, refused = candidates(p, scenes, args.limit_real)
            what = f"{len(names)} training tasks before the routing screen ({len(refused)} files refused)"
        print(f"  {p.name:11s} {p.kind:38s} {what}")
    print(f"{runs} runs x {args.steps:,} steps = {runs * args.steps:,} env steps ({', '.join(args.agents)}; seeds "
          f"{args.seeds}; cost limit {args.cost_limit:g})")


def stats_side_by_side(scenes: dict[str, list[str]], count: int, out: Path) -> str:
    """`scenario.stats` of the split's training side beside `count` synthetic WOMD-like scenes (the generator's
    set at seed 0, what the synthetic points train on): the study's complexity columns and the road measures."""
    from srpl_sumo.harness.scene_split import shared_root
    from srpl_sumo.report.tables import render_frame_markdown
    from srpl_sumo.scenario import find_scenario_files, load
    from srpl_sumo.scenario.stats import road_stats_table, stats_table
    from srpl_sumo.scenario.synthetic import generate_set

    real = [load(f) for f in scenes["train"]]
    # GPUDrive JSON has no lane widths or speed limits (defaults): these come from the ScenarioNet files of ../shared
    widths = [load(f) for f in find_scenario_files(shared_root() / "scenarios" / "womd_scenarionet")]
    sets = {f"real WOMD, split training side ({len(real)})": real,
            f"real WOMD ScenarioNet files, both sides ({len(widths)}: lane widths, limits from data)": widths,
            f"synthetic WOMD-like ({count}, seed {SYNTHETIC_SEED})": generate_set(SYNTHETIC_FLAVOUR, count,
                                                                                  SYNTHETIC_SEED)}
    names = list(sets)
    study = stats_table(sets).loc[names].drop(columns=["screened_out"])
    roads = road_stats_table(sets).loc[names]
    text = (render_frame_markdown(study, ".2f") + "\n\n" + render_frame_markdown(roads, ".3f") + "\n")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "stats.md", text)
    return text


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--points", nargs="+", default=None, metavar="NAME",
                   help=f"subset of the points ({', '.join(POINT_NAMES)}; default: all)")
    p.add_argument("--synthetic-sizes", type=int, nargs="+", default=[100, 1_000, 5_000],
                   help="synthetic WOMD-like points (scenes each)")
    p.add_argument("--mix-synthetic", type=int, default=1_000,
                   help=f"synthetic scenes beside the 70 real ones of the mixed point ({MIX_SHARE * 100:.0f}%% of episodes)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--steps", type=int, default=REAL_STEPS, help="env steps per run (the real preset's by default)")
    p.add_argument("--steps-per-epoch", type=int, default=20_000)
    p.add_argument("--agents", nargs="+", default=["ppo_lag"], help="bench_learning agents (ppo_lag, s-ppo_lag)")
    p.add_argument("--cost-limit", type=float, default=DRIVING_COST_LIMIT)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--hidden", type=int, nargs="+", default=[512, 256, 128])
    p.add_argument("--val-egos", type=int, default=0, metavar="K",
                   help="also judge on the validation scenes' K longest other logged drives (a table beside)")
    p.add_argument("--data-jobs", type=int, default=2, help="processes converting the tasks")
    p.add_argument("--limit-real", type=int, default=None, metavar="N",
                   help="smoke runs only: the first N real scenes of each point (use another --out)")
    p.add_argument("--cache", type=Path, default=ROOT / "sumo_nets")
    p.add_argument("--out", type=Path, default=ROOT / "reports" / "generalization")
    p.add_argument("--plan", action="store_true", help="print the points and their training tasks, then stop")
    p.add_argument("--no-eval", action="store_true", help="data and training only")
    p.add_argument("--train-corruption", default="", metavar="SPEC",
                   help="train every point under these sensor corruptions (the env's corruption=, e.g. random:all; "
                        "docs/corruptions.md): runs and rows are named POINT+corrupted-SPEC; evaluation stays clean")
    p.add_argument("--stats", type=int, nargs="?", const=200, default=None, metavar="N",
                   help="print scenario stats of the split's training side beside N synthetic WOMD-like scenes "
                        "(default 200; OUT/stats.md), then stop")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    known = make_points(args.synthetic_sizes, args.mix_synthetic)
    unknown = [n for n in args.points or () if n not in known]
    if unknown:
        print(f"error: --points: unknown {unknown}; choose from {', '.join(known)}", file=sys.stderr)
        return 2
    points = [known[n] for n in dict.fromkeys(args.points or known)]
    if args.train_corruption:
        from srpl_sumo.env.corruptions.spec import parse_corruption

        try:
            parse_corruption(args.train_corruption, "generalization_study", "--train-corruption")
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    scenes = real_scenes(args)
    if args.stats is not None:
        print(stats_side_by_side(scenes, args.stats, args.out))
        return 0
    print_plan(points, scenes, args)
    if args.plan:
        return 0
    data = {}
    for p in points:
        data[p.name] = prepare_point(p, scenes, args)
        d = data[p.name]
        print(f"data {p.name}: {len(d['tasks'])} tasks ({len(d['refused'])} refused), {d['wall_s']:.0f} s", flush=True)
    runs = make_runs(points, data, args)
    train_all([r for _, r in runs])
    if args.no_eval:
        return 0
    splits = {"val": scenes["val"], "nuscenes": scenes["nuscenes"]}
    if args.val_egos > 0:
        from bench_learning import other_ego_scenes

        splits["val_egos"] = other_ego_scenes(scenes["val"], args.val_egos)
    rows = []
    for p in points:
        mine = [r for q, r in runs if q is p]
        evals = evaluate_all(mine, splits, "reactive", "metadrive", "paper")
        for agent in dict.fromkeys(a for a, _, _, _ in mine):
            dirs = [d for a, _, _, d in mine if a == agent]
            rows.append(run_row(p, data[p.name], agent, args.seeds, evals, dirs, run_label(p, args)))
    table = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "generalization.csv", table.to_csv(index=False))
    from srpl_sumo.report.tables import render_frame_markdown

    head = (f"# Generalization study (issue 43)\n\n{args.steps:,} steps per run, seeds {args.seeds}, cost limit "
            f"{args.cost_limit:g}; metrics {', '.join(METRICS)} as mean over seeds (std over seeds); `seeds`: "
            f"finished runs; train cost: mean episode cost of the last epochs' rollouts (algos.train_cost)\n\n")
    atomic_write_text(args.out / "generalization.md", head + render_frame_markdown(table.set_index("point")) + "\n")
    paths = plot(table, args.out)
    print(render_frame_markdown(table.set_index("point")))
    print("wrote", args.out / "generalization.md", *paths)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
