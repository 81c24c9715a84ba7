"""The data cell at scale: a generated set in WOMD-style TFRecord shards, split, converted and described.

    python benchmarks/perf/bench_data.py [--scenarios 5000] [--val 1000] [--jobs 2] [--shard-size 250] [--work DIR]

Step 1 (a child process, not measured) writes `--scenarios` WOMD-like synthetic scenarios as TFRecord
shards of `--shard-size` records (the layout of the raw WOMD release). Step 2 runs the data cell on them
as user data in a fresh child process and prints: wall time, peak resident memory of the cell's process
and of its conversion workers, the conversion cache and extracted scenarios on disk, and what failed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

GENERATE = """
import sys
from pathlib import Path
from srpl_sumo.scenario import write_tfrecord
from srpl_sumo.scenario.synthetic import generate_scenario
n, shard, out = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
out.mkdir(parents=True, exist_ok=True)
for start in range(0, n, shard):
    path = out / f"synthetic.tfrecord-{start // shard:05d}"
    if not path.is_file():
        write_tfrecord([generate_scenario("womd-like", 0, index=i) for i in range(start, min(n, start + shard))], path)
"""

CELL = """
import json, resource, sys, time
from pathlib import Path
from srpl_sumo.harness.cells import Cell, run_cell, execute_cell
source, val, train, jobs, run = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
cell = Cell("data-womd", "data", {"dataset": "womd", "source": source, "train_count": train, "val_count": val,
                                  "split_seed": 0})
t0 = time.perf_counter()
res = run_cell(execute_cell, cell, run, {"cache_root": str(Path(run) / "nets"), "data_jobs": jobs})
wall = time.perf_counter() - t0
print(json.dumps({"res": res, "wall_s": wall,
                  "rss_self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rss_children_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.exists() else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=int, default=5000)
    ap.add_argument("--val", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--shard-size", type=int, default=250)
    ap.add_argument("--work", type=Path, default=ROOT / "reports" / "bench_data")
    args = ap.parse_args()
    env = {"PYTHONPATH": str(ROOT)}
    import os

    env = {**os.environ, **env}
    shards = args.work / "source"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", GENERATE, str(args.scenarios), str(args.shard_size), str(shards)],
                   check=True, env=env)
    gen_s = time.perf_counter() - t0
    run = args.work / f"run-n{args.scenarios}-j{args.jobs}"
    out = subprocess.run([sys.executable, "-c", CELL, str(shards), str(args.val), str(args.scenarios - args.val),
                          str(args.jobs), str(run)], check=True, env=env, capture_output=True, text=True)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    res = m["res"]
    cell = run / "cells" / "data-womd"
    print(f"set: {args.scenarios} WOMD-like synthetic scenarios in {len(list(shards.iterdir()))} TFRecord shards "
          f"({_du(shards) / 2**20:.1f} MB; generated in {gen_s:.0f} s, not part of the cell)")
    print(f"{'scenarios':>9} {'jobs':>4} {'cell wall s':>11} {'s/scenario':>10} {'peak RSS cell MB':>16} "
          f"{'peak RSS worker MB':>18} {'cache MB':>8} {'extracted MB':>12} {'failed':>6}")
    print(f"{args.scenarios:>9} {args.jobs:>4} {m['wall_s']:>11.0f} {m['wall_s'] / args.scenarios:>10.3f} "
          f"{m['rss_self_mb']:>16.0f} {m['rss_children_mb']:>18.0f} {_du(run / 'nets') / 2**20:>8.1f} "
          f"{_du(cell / 'scenarios') / 2**20:>12.1f} {res.get('result', {}).get('failed', res.get('error'))!s:>6}")
    print(f"split: {res.get('result')}")
    return 0 if res.get("ok") else 1


if __name__ == "__main__":
    sys.exit(main())
