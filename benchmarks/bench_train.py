"""Training throughput on the driving env: end-to-end env steps/s (collection + updates) and collection-only
steps/s for 1 and 2 workers and 1 and 2 torch threads, against raw env stepping (random actions, no learner,
the same workers) measured in the same run; and the update time per epoch of each algorithm on one fixed
batch of driving data.

    python benchmarks/bench_train.py [--scenarios PATH...] [--epoch-steps 4096] [--repeats 3] [--device cpu]
                                     [--algo ppo_lag] [--srpl] [--skip-update]

Each worker collects its whole segment of the epoch on its own (`EnvWorkers`); the trainer only waits, then
updates. The PPO family stops its passes over the epoch early on KL, so update time varies with the data:
the mean number of passes is printed, and each run counts epochs 2..N together (epoch 1 pays start-up). Target (issue 5): >= 500 env steps/s end-to-end on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENARIOS = ROOT.parent / "shared" / "scenarios" / "womd_scenarionet"


def _env_kwargs(args) -> dict:
    return {"scenarios": [str(p) for p in args.scenarios], "traffic": "reactive", "cache_root": args.cache}


def raw_env_sps(args, workers: int, repeat: int) -> float:
    """Random-action steps/s of the same envs in the same worker layout as training, no learner."""
    from srpl_sumo.env import EnvWorkers, env_factory
    from srpl_sumo.env.workers import random_actions

    per_env = max(1, args.epoch_steps // workers)
    pool = EnvWorkers([env_factory(_env_kwargs(args)) for _ in range(workers)], in_process=workers == 1)
    try:
        pool.run(random_actions, [{"seed": i, "steps": 20} for i in range(workers)])  # imports, scenarios
        t0 = time.perf_counter()
        pool.run(random_actions, [{"seed": 100 * repeat + i, "steps": per_env} for i in range(workers)])
        return per_env * workers / (time.perf_counter() - t0)
    finally:
        pool.close()


def end_to_end(args, workers: int, threads: int, algo: str) -> dict[str, float]:
    """Epochs 2..N of a real training run (epoch 1 pays imports, SUMO starts and scenario preparation):
    end-to-end and collection-only steps/s, update seconds per epoch and passes per epoch, over those epochs."""
    from srpl_sumo.algos import TrainConfig, train

    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(algo=algo, env_kwargs=_env_kwargs(args), total_steps=args.epochs * args.epoch_steps,
                          steps_per_epoch=args.epoch_steps, num_workers=workers, device=args.device, seed=0,
                          srpl=args.srpl, torch_threads=threads)
        run = train(cfg, Path(tmp) / "run", progress=False)
        timing = _rows(run / "timing.csv")[1:]
        progress = _rows(run / "progress.csv")[1:]
    collect = sum(r["time/collect_s"] for r in timing)
    update = sum(r["time/update_s"] + r["time/s2c_s"] for r in timing)
    steps = args.epoch_steps * len(timing)
    passes = [r["charts/update_passes"] for r in progress if "charts/update_passes" in r]
    return {"e2e": steps / (collect + update), "collect": steps / collect, "update_s": update / len(timing),
            "passes": statistics.mean(passes) if passes else float("nan")}


def _rows(path: Path) -> list[dict[str, float]]:
    lines = path.read_text().splitlines()
    out = []
    for line in lines[1:]:
        row = {}
        for k, v in zip(lines[0].split(","), line.split(",")):
            try:
                row[k] = float(v)
            except ValueError:
                pass
        out.append(row)
    return out


def update_times(args) -> dict[str, float]:
    """Median seconds of one learner.update on a fixed batch of real driving data, per algorithm."""
    import torch

    from srpl_sumo.algos import ALGORITHMS, TrainConfig
    from srpl_sumo.algos.core.trainer import Trainer, make_learner

    cfg = TrainConfig(algo="ppo", env_kwargs=_env_kwargs(args), total_steps=args.update_batch,
                      steps_per_epoch=args.update_batch, device=args.device, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp) / "data", progress=False)
        buf, _ = trainer.collector.collect(args.update_batch, seed=0)
        trainer.workers.close()
    torch.set_num_threads(cfg.torch_threads)
    out = {}
    for algo in ALGORITHMS:
        times = []
        for r in range(args.repeats):
            torch.manual_seed(r)
            learner = make_learner(TrainConfig(algo=algo, device=args.device, env_kwargs=_env_kwargs(args)),
                                   trainer.obs_dim, trainer.act_dim)
            batch = buf.batch(learner.device)
            if args.device.startswith("cuda"):
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            learner.update(batch, jc=2.0)
            if args.device.startswith("cuda"):
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t0)
        out[algo] = statistics.median(times)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenarios", nargs="+", type=Path, default=[DEFAULT_SCENARIOS])
    p.add_argument("--epoch-steps", type=int, default=4096, help="env steps per epoch for the end-to-end runs")
    p.add_argument("--epochs", type=int, default=4, help="epochs per end-to-end run; the first is not counted")
    p.add_argument("--update-batch", type=int, default=2048, help="samples in the batch of the update timings")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--algo", default="ppo_lag", help="algorithm of the end-to-end runs")
    p.add_argument("--srpl", action="store_true", help="end-to-end runs with SRPL (S2C augmentation)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--cache", default=str(ROOT / "sumo_nets"))
    p.add_argument("--skip-update", action="store_true")
    args = p.parse_args(argv)
    try:
        import srpl_sumo.env  # noqa: F401
        from srpl_sumo.env import make_vector_env  # noqa: F401
    except ImportError as e:
        print(f"bench_train: the driving env is unavailable ({e}); nothing to measure", file=sys.stderr)
        return 2
    missing = [s for s in args.scenarios if not s.exists()]
    if missing:
        print(f"bench_train: scenarios not found: {', '.join(map(str, missing))}", file=sys.stderr)
        return 2

    print(f"## end-to-end env steps/s ({'S-' if args.srpl else ''}{args.algo}, epochs 2-{args.epochs} of "
          f"{args.epoch_steps} steps, "
          f"hidden [512, 256, 128], device {args.device}, median of {args.repeats}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    print("| workers | torch threads | raw env steps/s | collection steps/s | ratio collect/raw | update s/epoch "
          "| update passes/epoch | end-to-end steps/s | ratio e2e/raw | target 500 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for workers in (1, 2):
        raw = statistics.median(raw_env_sps(args, workers, r) for r in range(args.repeats))
        for threads in (1, 2):
            runs = [end_to_end(args, workers, threads, args.algo) for _ in range(args.repeats)]
            med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            e2e = med["e2e"]
            print(f"| {workers} | {threads} | {raw:.0f} | {med['collect']:.0f} | {med['collect'] / raw:.2f} "
                  f"| {med['update_s']:.2f} | {med['passes']:.1f} | {e2e:.0f} | {e2e / raw:.2f} "
                  f"| {'met' if e2e >= 500 else 'not met'} |", flush=True)
    if not args.skip_update:
        times = update_times(args)
        base = times["ppo"]
        print(f"\n## update time per epoch ({args.update_batch} samples, hidden [512, 256, 128], "
              f"device {args.device}, median of {args.repeats})")
        print("| algorithm | update s | s per 1k samples | ratio vs ppo |")
        print("|---|---|---|---|")
        for algo, t in times.items():
            print(f"| {algo} | {t:.2f} | {t / args.update_batch * 1000:.3f} | {t / base:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
