"""Conversion cost per scenario: uncached (fresh cache) and cached (lookup), per dataset.

    python benchmarks/perf/bench_convert.py [--repeats 3] [--limit N] [--json OUT]

Prints median and p90 seconds per scenario; the cached/uncached ratio is measured in the same run.
Targets: median <= 1.0 s uncached, <= 20 ms cached.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from srpl_sumo.net import convert
from srpl_sumo.scenario import find_scenario_files, load
from srpl_sumo.utils.io import atomic_write_json
from srpl_sumo.utils.provenance import versions

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "scenarios"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*", default=[str(SHARED)])
    ap.add_argument("--repeats", type=int, default=3, help="uncached conversions per scenario")
    ap.add_argument("--limit", type=int, default=0, help="at most this many scenario files")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)
    files = find_scenario_files(args.paths)[: args.limit or None]
    uncached: dict[str, list[float]] = defaultdict(list)
    cached: dict[str, list[float]] = defaultdict(list)
    for f in files:
        sc = load(f)
        per_u, per_c = [], []
        for _ in range(args.repeats):
            root = Path(tempfile.mkdtemp(prefix="bench_convert_"))
            try:
                t = time.perf_counter()
                convert(sc, root)
                per_u.append(time.perf_counter() - t)
                for _ in range(5):
                    t = time.perf_counter()
                    convert(sc, root)
                    per_c.append(time.perf_counter() - t)
            finally:
                shutil.rmtree(root, ignore_errors=True)
        uncached[sc.dataset].append(float(np.median(per_u)))
        cached[sc.dataset].append(float(np.median(per_c)))
        print(f"  {sc.dataset:10s} {sc.scenario_id[:40]:40s} {np.median(per_u):6.3f} s  {1000 * np.median(per_c):6.2f} ms",
              file=sys.stderr)
    rows = []
    for ds in sorted(uncached) + ["all"]:
        u = sum(uncached.values(), []) if ds == "all" else uncached[ds]
        c = sum(cached.values(), []) if ds == "all" else cached[ds]
        rows.append({"dataset": ds, "scenarios": len(u), "uncached_median_s": float(np.median(u)),
                     "uncached_p90_s": float(np.percentile(u, 90)), "cached_median_ms": 1000 * float(np.median(c)),
                     "cached_p90_ms": 1000 * float(np.percentile(c, 90)),
                     "uncached_over_cached": float(np.median(u) / max(np.median(c), 1e-9))})
    print(f"{'dataset':10s} {'n':>3s} {'uncached med s':>15s} {'p90 s':>7s} {'cached med ms':>14s} {'p90 ms':>7s} {'ratio':>7s}")
    for r in rows:
        print(f"{r['dataset']:10s} {r['scenarios']:3d} {r['uncached_median_s']:15.3f} {r['uncached_p90_s']:7.3f} "
              f"{r['cached_median_ms']:14.2f} {r['cached_p90_ms']:7.2f} {r['uncached_over_cached']:7.0f}")
    print("targets: uncached median <= 1.0 s, cached median <= 20 ms")
    if args.json:
        atomic_write_json(args.json, {"rows": rows, "repeats": args.repeats, "versions": versions()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
