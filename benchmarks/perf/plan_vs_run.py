"""How far `run_matrix.py --plan` was from a finished run: estimated against measured seconds per cell kind.

    python benchmarks/perf/plan_vs_run.py reports/quick [--calibration reports/calibration.json] [--cpus N]

Reads the run's spec.json, every cell's done.json (`wall_s`) and run.json (the run's wall time), prices the
same cells with the saved calibration for that spec (`--plan`'s cost model; none saved: calibrates now), and
prints per kind the estimated and measured sum of cell seconds and the ratio, then the estimated and measured
wall time of the whole run. A ratio of 1.00 is a perfect plan; the issue asks for within 30% (0.70-1.30).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from srpl_sumo.harness.cells import cell_dir, matrix_cells
from srpl_sumo.harness.plan import cell_seconds, load_or_calibrate, make_plan
from srpl_sumo.harness.spec import MatrixSpec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--calibration", type=Path, default=Path("reports") / "calibration.json")
    p.add_argument("--cpus", type=int, help="cores the run had (default: this machine's)")
    p.add_argument("--data-jobs", type=int, default=1)
    args = p.parse_args(argv)
    try:
        spec = MatrixSpec.from_dict(json.loads((args.run_dir / "spec.json").read_text(encoding="utf-8")))
        run = json.loads((args.run_dir / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, TypeError) as e:
        print(f"{args.run_dir}: spec.json / run.json: {e}", file=sys.stderr)
        return 2
    tp = load_or_calibrate(spec, args.calibration)
    cpus = args.cpus or os.cpu_count() or 1
    rows: dict[str, list[float]] = {}
    missing = 0
    for c in matrix_cells(spec):
        done = cell_dir(args.run_dir, c.cell_id) / "done.json"
        if not done.is_file():
            missing += 1
            continue
        real = float(json.loads(done.read_text(encoding="utf-8")).get("wall_s", 0.0))
        est = cell_seconds(c, spec, tp, args.data_jobs, cpus)
        r = rows.setdefault(c.kind, [0, 0.0, 0.0])
        r[0] += 1
        r[1] += est
        r[2] += real
    plan = make_plan(spec, tp, local_cpus=cpus, data_jobs=args.data_jobs)
    print(f"plan vs run `{args.run_dir}` (spec {spec.name}, hash {spec.spec_hash()}); throughput: {tp.source}")
    print("| cells | count | estimated cell s | measured cell s | estimate / measured |")
    print("|---|---|---|---|---|")
    for kind in ("data", "train", "obs", "eval", "stab"):
        if kind in rows:
            n, est, real = rows[kind]
            print(f"| {kind} | {n} | {est:,.0f} | {real:,.0f} | {est / max(real, 1e-9):.2f} |")
    wall = float(run.get("wall_s", 0.0))
    print(f"| whole run, wall time ({cpus} cores) | | {plan.local_wall_s:,.0f} | {wall:,.0f} | "
          f"{plan.local_wall_s / max(wall, 1e-9):.2f} |")
    if missing:
        print(f"\n{missing} cells have no done.json (an unfinished run): the wall-time row compares unlike things")
    return 0


if __name__ == "__main__":
    sys.exit(main())
