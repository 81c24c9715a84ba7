"""Median load time per real scenario per format (ScenarioNet pickle, GPUDrive JSON, TFRecord
written from the real pickles), against the bare parse of the same bytes measured in the same run
(the restricted unpickler alone -- never a plain `pickle.loads` on outside data --, `json.loads`,
protobuf `ParseFromString` of the TFRecord payload).

    python benchmarks/perf/bench_load.py [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from srpl_sumo.scenario import find_scenario_files, load, write_tfrecord
from srpl_sumo.scenario.safe_pickle import restricted_loads
from srpl_sumo.scenario.tfrecord import iter_records
from srpl_sumo.scenario.womd_proto import MESSAGES

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "scenarios"


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _bare_tfrecord(path: Path) -> None:
    for rec in iter_records(path):
        MESSAGES["Scenario"]().ParseFromString(rec)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--data", type=Path, default=SHARED)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    files = find_scenario_files([args.data])
    pickles = [f for f in files if f.suffix == ".pkl"]
    jsons = [f for f in files if f.suffix == ".json"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tfrecords = []
        for f in pickles:
            out = Path(tmp) / (f.stem + ".tfrecord")
            write_tfrecord([load(f)], out)
            tfrecords.append(out)
        bare = {"scenarionet pickle": lambda p: restricted_loads(p.read_bytes(), p),
                "gpudrive json": lambda p: json.loads(p.read_text()),
                "womd tfrecord": _bare_tfrecord}
        for fmt, group in (("scenarionet pickle", pickles), ("gpudrive json", jsons), ("womd tfrecord", tfrecords)):
            if not group:
                continue
            ours = [_median_s(lambda p=p: load(p), args.repeats) for p in group]
            base = [_median_s(lambda p=p, f=bare[fmt]: f(p), args.repeats) for p in group]
            mb = [p.stat().st_size / 1e6 for p in group]
            rows.append({"format": fmt, "files": len(group), "median_MB": statistics.median(mb),
                         "load_ms": 1e3 * statistics.median(ours), "bare_parse_ms": 1e3 * statistics.median(base),
                         "ratio": statistics.median(o / b for o, b in zip(ours, base))})
    if args.json:
        print(json.dumps({"repeats": args.repeats, "rows": rows}, indent=2))
        return 0
    print(f"median over files of the median of {args.repeats} repeats (load = read + restricted parse + model + validate)")
    print(f"{'format':<20}{'files':>6}{'MB':>8}{'load ms':>10}{'bare ms':>10}{'ratio':>8}")
    for r in rows:
        print(f"{r['format']:<20}{r['files']:>6}{r['median_MB']:>8.2f}{r['load_ms']:>10.1f}{r['bare_parse_ms']:>10.1f}"
              f"{r['ratio']:>8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
