"""Env throughput: steps/s per process, reset time, peak RSS, time split, ratio to bare simulationStep.

    python benchmarks/bench_env.py [--json] [--steps 300] [--repeats 3]

Rows: policy (random, expert) x traffic (replay, reactive) x set (real WOMD, real nuScenes, synthetic).
Per row the median over repeats of CPU-time steps/s (the machine may be shared: wall-clock is also shown),
reset time from the cache (median), SUMO / sensors+reward / rest split, and the ratio of the env step
to a bare `simulationStep` of the same scenario with the same traffic (the reactive run replayed with
SUMO only). Last, two worker processes vs one (vector env, CPU-bound speed-up).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "scenarios"


def _sets() -> dict[str, dict]:
    return {"womd": {"scenarios": str(SHARED / "womd_scenarionet")},
            "nuscenes": {"scenarios": str(SHARED / "nuscenes_scenarionet")},
            "synthetic": {"synthetic": "womd-like", "synthetic_count": 3, "synthetic_seed": 0}}


def _run(env, policy: str, steps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    resets, n = [], 0
    env.timings.update(sumo_s=0.0, sensors_s=0.0, steps=0)
    c0, w0 = time.process_time(), time.perf_counter()
    t = time.perf_counter()
    env.reset(seed=seed)
    resets.append(time.perf_counter() - t)
    while n < steps:
        a = rng.uniform(-1, 1, 2) if policy == "random" else np.zeros(2)
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            t = time.perf_counter()
            env.reset()
            resets.append(time.perf_counter() - t)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    tm = env.timings
    return {"cpu_steps_per_s": n / cpu, "wall_steps_per_s": n / wall, "reset_ms": 1e3 * float(np.median(resets)),
            "sumo_ms": 1e3 * tm["sumo_s"] / max(tm["steps"], 1), "sensors_ms": 1e3 * tm["sensors_s"] / max(tm["steps"], 1),
            "step_ms": 1e3 * wall / n}


def _bare_step_ms(env, steps: int) -> float:
    """Bare simulationStep with the same reactive traffic: the env's own SUMO, stepping only."""
    env.reset(seed=0)
    sess = env.session
    t = time.perf_counter()
    for k in range(1, steps + 1):
        env.traffic.before_step(env.prep.first_step + k)
        sess.step()
    return 1e3 * (time.perf_counter() - t) / steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.env.driving_env import DrivingConfig, ScenarioDrivingEnv

    rows = []
    for set_name, kw in _sets().items():
        for traffic in ("replay", "reactive"):
            for policy in ("random", "expert"):
                cfg = DrivingConfig(ego_control="log_replay" if policy == "expert" else "policy")
                env = ScenarioDrivingEnv(traffic=traffic, cache_root=args.cache_root, config=cfg, **kw)
                for i in range(env.num_scenarios):
                    env.prepare(i)  # conversion (cache) outside the timing
                reps = [_run(env, policy, args.steps, seed) for seed in range(args.repeats)]
                row = {k: float(np.median([r[k] for r in reps])) for k in reps[0]}
                row["bare_step_ms"] = _bare_step_ms(env, 80) if traffic == "reactive" else 0.0
                row["ratio_vs_bare"] = row["step_ms"] / row["bare_step_ms"] if row["bare_step_ms"] else float("nan")
                row.update(set=set_name, traffic=traffic, policy=policy)
                rows.append(row)
                env.close()
    peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    scaling = _two_vs_one(args)
    if args.json:
        print(json.dumps({"rows": rows, "peak_rss_mb": peak_rss_mb, "workers": scaling}, indent=2))
        return 0
    print("| set | traffic | policy | steps/s (CPU) | steps/s (wall) | reset ms | SUMO ms | sensors+reward ms | "
          "bare step ms | env/bare |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['set']} | {r['traffic']} | {r['policy']} | {r['cpu_steps_per_s']:.0f} | {r['wall_steps_per_s']:.0f} | "
              f"{r['reset_ms']:.1f} | {r['sumo_ms']:.3f} | {r['sensors_ms']:.3f} | {r['bare_step_ms']:.3f} | "
              f"{r['ratio_vs_bare']:.1f} |")
    print(f"\npeak RSS (this process): {peak_rss_mb:.0f} MB")
    print(f"vector env, random policy, real WOMD reactive: 1 worker {scaling['one']:.0f} steps/s, "
          f"2 workers {scaling['two']:.0f} steps/s, ratio {scaling['two'] / scaling['one']:.2f}")
    return 0


def _two_vs_one(args) -> dict:
    from srpl_sumo.env.vector import make_vector_env

    out = {}
    for name, n in (("one", 1), ("two", 2)):
        vec = make_vector_env({"scenarios": str(SHARED / "womd_scenarionet"), "traffic": "reactive",
                               "cache_root": args.cache_root}, num_envs=n, seed=0, asynchronous=True)
        rng = np.random.default_rng(0)
        steps = args.steps
        t = time.perf_counter()
        for _ in range(steps):
            vec.step(rng.uniform(-1, 1, (n, 2)).astype(np.float32))
        out[name] = n * steps / (time.perf_counter() - t)
        vec.close()
    return out


if __name__ == "__main__":
    sys.exit(main())
