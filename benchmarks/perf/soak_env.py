"""Soak: many random-action episodes over every real and synthetic scenario, both traffic modes.

    python benchmarks/perf/soak_env.py [--episodes 2000] [--workers 2] [--synthetic 6]

Counts unhandled errors (exceptions out of the vector env), worker restarts, SUMO failures reported
in episodes (`simulation_error`), and processes left behind after close (multiprocessing's
resource_tracker is its own helper: one per parent process for the parent's life, counted apart), and
the workers' largest RSS at 1/4, 1/2 and the end of each mode (growth after every scenario is prepared = a leak). Prints one table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import psutil
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "scenarios"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--synthetic", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.env.vector import make_vector_env
    from srpl_sumo.scenario import find_scenario_files
    from srpl_sumo.scenario.synthetic import generate_set

    files = [str(p) for p in find_scenario_files(SHARED)]
    synthetic = generate_set("womd-like", args.synthetic // 2, args.seed) + \
        generate_set("nuplan-like", args.synthetic - args.synthetic // 2, args.seed)
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    results = []
    per_mode = args.episodes // 2
    t0 = time.perf_counter()
    for traffic in ("replay", "reactive"):
        counts = {"episodes": 0, "unhandled": 0, "restarts": 0, "sim_errors": 0, "crash_eps": 0, "oor_eps": 0,
                  "rss_quarter_mb": float("nan"), "rss_half_mb": float("nan"), "rss_end_mb": float("nan")}
        kwargs = {"scenarios": files, "scenario_objects": synthetic, "traffic": traffic, "cache_root": args.cache_root}
        vec = make_vector_env(kwargs, num_envs=args.workers, seed=args.seed, asynchronous=True)
        rng = np.random.default_rng(args.seed)
        bar = tqdm(total=per_mode, desc=f"soak {traffic}", unit="ep")
        try:
            while counts["episodes"] < per_mode:
                try:
                    _, _, term, trunc, infos = vec.step(rng.uniform(-1, 1, (args.workers, 2)).astype(np.float32))
                except Exception as e:  # noqa: BLE001  (the soak counts whatever escapes)
                    counts["unhandled"] += 1
                    print(f"unhandled: {type(e).__name__}: {e}", file=sys.stderr)
                    vec.close()
                    vec = make_vector_env(kwargs, num_envs=args.workers, seed=args.seed + counts["unhandled"])
                    continue
                done = np.flatnonzero(term | trunc)
                for i in done:
                    final = {k: ({kk: vv[i] for kk, vv in v.items()} if isinstance(v, dict) else v[i])
                             for k, v in infos.get("final_info", {}).items() if not k.startswith("_")}
                    counts["episodes"] += 1
                    counts["sim_errors"] += int(bool(final.get("simulation_error", "")))
                    ep = final.get("episode_summary")
                    if isinstance(ep, dict):
                        counts["crash_eps"] += int(np.asarray(ep.get("crash_steps", 0)) > 0)
                        counts["oor_eps"] += int(bool(ep.get("out_of_road", False)))
                    bar.update(1)
                    if counts["episodes"] in (per_mode // 4, per_mode // 2):  # scenarios are prepared lazily
                        key = "rss_quarter_mb" if counts["episodes"] == per_mode // 4 else "rss_half_mb"
                        counts[key] = _workers_rss_mb(vec)
            counts["restarts"] = vec.restarts
            counts["rss_end_mb"] = _workers_rss_mb(vec)
        finally:
            bar.close()
            vec.close()
        results.append((traffic, counts))
    time.sleep(1.0)
    alive = [p for p in psutil.Process().children(recursive=True) if p.pid not in before and p.is_running()
             and p.status() != psutil.STATUS_ZOMBIE]
    # multiprocessing's resource_tracker: one per parent process for its whole life, not one per worker
    helpers = [p for p in alive if "resource_tracker" in " ".join(p.cmdline())]
    leaked = [p for p in alive if p not in helpers]
    print(f"\n{len(files)} real + {len(synthetic)} synthetic scenarios, {args.workers} workers, "
          f"{time.perf_counter() - t0:.0f} s")
    print("| traffic | episodes | unhandled errors | worker restarts | SUMO errors | episodes with crash | with OOR | "
          "worker RSS MB at 1/4 | 1/2 | end |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for traffic, c in results:
        print(f"| {traffic} | {c['episodes']} | {c['unhandled']} | {c['restarts']} | {c['sim_errors']} | "
              f"{c['crash_eps']} | {c['oor_eps']} | {c['rss_quarter_mb']:.0f} | {c['rss_half_mb']:.0f} | "
              f"{c['rss_end_mb']:.0f} |")
    print(f"leaked processes: {len(leaked)}" + "".join(f"\n  leaked: pid {p.pid} {' '.join(p.cmdline())[:120]}"
                                                    for p in leaked))
    print(f"multiprocessing resource_tracker helpers alive: {len(helpers)} (expected <= 1)")
    return 1 if leaked or len(helpers) > 1 or any(c["unhandled"] for _, c in results) else 0


def _workers_rss_mb(vec) -> float:
    """Largest resident set of the workers now (MB): growth from warm-up to the end would be a leak."""
    sizes = []
    for pid in vec.worker_pids():
        try:
            sizes.append(psutil.Process(pid).memory_info().rss / 2**20)
        except psutil.Error:
            pass
    return max(sizes, default=float("nan"))


if __name__ == "__main__":
    sys.exit(main())
