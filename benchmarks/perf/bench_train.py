"""Training throughput on the driving env: where an epoch's time goes (collection, of it the env resets, the
update) and end-to-end env steps/s, for today's update path (the baseline) and the threaded one, measured in
the same run, alternating, median of repeats; then the update time per epoch of each algorithm.

    python benchmarks/perf/bench_train.py [--scenarios PATH...] [--epoch-steps 4096] [--epochs 4] [--repeats 3]
                                     [--workers 2] [--algo ppo_lag] [--srpl] [--skip-update] [--device cpu]
    python benchmarks/perf/bench_train.py --profile [--profile-steps 2000]   # cProfile of one epoch, in-process

Variants (PPOLag by default, [512, 256, 128] networks, `--workers` env worker processes):
- the baseline, "sequential update, 2 intra-op threads": the three networks' minibatch steps one after the
  other, torch ops on two intra-op threads (what `srpl-sumo train` did before the threaded update);
- "sequential update, 1 thread" (what the harness's cells do; the same floats as the threaded update);
- "threaded update": the critics' steps on one thread each beside the actor's, single-threaded ops
  (`Learner.critic_steps`, `srpl-sumo train`'s default on two cores).
Each run counts epochs 2..N (epoch 1 pays imports, SUMO starts and scenario preparation). The PPO family stops
its passes over the epoch early on KL, so update time varies with the data: the mean passes are printed. CPU
columns (the workers' CPU seconds per epoch, summed over workers, and the trainer process's during the update)
are what a loaded machine distorts least; wall-clock figures need a quiet one (the load average is printed
before and after each table). Target (issue 13): >= 1,100 end-to-end env steps/s, PPOLag, 2 workers, 2 cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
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


VARIANTS = {"baseline: sequential update, 2 intra-op threads": (2, 1), "sequential update, 1 thread": (1, 1),
            "threaded update (update_threads 2)": (2, 2)}
"""Variant name -> (torch_threads, the learner's update_threads)."""
BASELINE = "baseline: sequential update, 2 intra-op threads"


def end_to_end(args, workers: int, threads: tuple[int, int], algo: str) -> dict[str, float]:
    """Epochs 2..N of a real training run: steps/s end to end and of collection alone, and per epoch the
    collection, reset, update seconds, the update passes and the CPU seconds of workers and update."""
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.trainer import Trainer

    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(algo=algo, env_kwargs=_env_kwargs(args), total_steps=args.epochs * args.epoch_steps,
                          steps_per_epoch=args.epoch_steps, num_workers=workers, device=args.device, seed=0,
                          srpl=args.srpl, torch_threads=threads[0])
        trainer = Trainer(cfg, Path(tmp) / "run", progress=False)
        trainer.learner.update_threads = threads[1]
        run = trainer.run()
        timing = _rows(run / "timing.csv")[1:]
        progress = _rows(run / "progress.csv")[1:]
    n = len(timing)

    def per_epoch(key: str) -> float:
        return sum(r.get(key, float("nan")) for r in timing) / n

    collect, update = per_epoch("time/collect_s"), per_epoch("time/update_s") + per_epoch("time/s2c_s")
    passes = [r["charts/update_passes"] for r in progress if "charts/update_passes" in r]
    return {"e2e": args.epoch_steps / (collect + update), "collect_sps": args.epoch_steps / collect,
            "collect_s": collect, "reset_s": per_epoch("time/reset_s"), "update_s": update,
            "slowest_s": per_epoch("time/segment_max_s"), "mean_seg_s": per_epoch("time/segment_mean_s"),
            "worker_cpu_s": per_epoch("time/worker_cpu_s"), "update_cpu_s": per_epoch("time/update_cpu_s"),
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


def profile(args) -> None:
    """cProfile of one epoch in this process (one env): collection, then the update; the top entries of each."""
    import cProfile
    import pstats

    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.trainer import Trainer

    def show(prof: cProfile.Profile, what: str) -> None:
        print(f"\n## profile: {what} ({args.profile_steps} steps, one in-process env; load average "
              f"{os.getloadavg()[0]:.1f})")
        pstats.Stats(prof, stream=sys.stdout).sort_stats("cumulative").print_stats(25)

    cfg = TrainConfig(algo=args.algo, env_kwargs=_env_kwargs(args), total_steps=args.profile_steps,
                      steps_per_epoch=args.profile_steps, device=args.device, seed=0, srpl=args.srpl)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp) / "run", progress=False)
        try:
            trainer.collector.collect(100, seed=1)  # imports, SUMO start, scenario preparation
            prof = cProfile.Profile()
            buf, _ = prof.runcall(trainer.collector.collect, args.profile_steps, 0)
            show(prof, "collection")
            prof = cProfile.Profile()
            prof.runcall(trainer.learner.update, buf.batch(trainer.learner.device), trainer.collector.jc)
            show(prof, "update")
        finally:
            trainer.workers.close()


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
    p.add_argument("--workers", type=int, default=2, help="env worker processes of the end-to-end runs")
    p.add_argument("--srpl", action="store_true", help="end-to-end runs with SRPL (S2C augmentation)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--cache", default=str(ROOT / "sumo_nets"))
    p.add_argument("--skip-update", action="store_true")
    p.add_argument("--profile", action="store_true", help="only profile one epoch (collection, update) in-process")
    p.add_argument("--profile-steps", type=int, default=2000)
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

    if args.profile:
        profile(args)
        return 0
    print(f"## where an epoch goes and end-to-end env steps/s ({'S-' if args.srpl else ''}{args.algo}, "
          f"{args.workers} workers, epochs 2-{args.epochs} of {args.epoch_steps} steps, hidden [512, 256, 128], "
          f"device {args.device}, median of {args.repeats}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs at the start)")
    raw = statistics.median(raw_env_sps(args, args.workers, r) for r in range(args.repeats))
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in VARIANTS}
    for _ in range(args.repeats):  # alternate, so that a change in the machine's load hits both alike
        for name, threads in VARIANTS.items():
            runs[name].append(end_to_end(args, args.workers, threads, args.algo))
            print(f"  {name}: {runs[name][-1]['e2e']:.0f} steps/s end to end (load average "
                  f"{os.getloadavg()[0]:.1f})", file=sys.stderr, flush=True)
    print("| update | collection s/epoch | slowest / mean worker s | of it env resets s (per worker) "
          "| update s/epoch | update passes "
          "| workers' CPU s/epoch | update CPU s/epoch | collection steps/s | end-to-end steps/s "
          "| ratio vs baseline | target 1,100 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    base = statistics.median(r["e2e"] for r in runs[BASELINE])
    for name, rs in runs.items():
        med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
        print(f"| {name} | {med['collect_s']:.2f} | {med['slowest_s']:.2f} / {med['mean_seg_s']:.2f} "
              f"| {med['reset_s']:.2f} | {med['update_s']:.2f} "
              f"| {med['passes']:.1f} | {med['worker_cpu_s']:.2f} | {med['update_cpu_s']:.2f} "
              f"| {med['collect_sps']:.0f} | {med['e2e']:.0f} | {med['e2e'] / base:.2f} "
              f"| {'met' if med['e2e'] >= 1100 else 'not met'} |", flush=True)
    print(f"\nraw env steps/s (random actions, no learner, the same {args.workers} workers): {raw:.0f}; "
          f"load average {os.getloadavg()[0]:.1f} at the end")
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
