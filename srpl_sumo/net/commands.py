"""`srpl-sumo convert` and `srpl-sumo view`."""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from ..utils import checks


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("convert", help="convert scenarios to SUMO networks (cached)")
    p.add_argument("paths", nargs="+", metavar="PATH", help="scenario files or folders")
    p.add_argument("--out", required=True, metavar="DIR", help="cache root (e.g. sumo_nets)")
    p.add_argument("--jobs", type=checks.cli_positive_int, default=1, metavar="N", help="worker processes (default 1)")
    p.set_defaults(func=_convert_cmd)

    v = subparsers.add_parser("view", help="write a .sumocfg and a PNG overlay of a converted scenario")
    v.add_argument("scenario", metavar="SCENARIO", help="scenario file")
    v.add_argument("--out", default=None, metavar="DIR", help="output folder (default: the cache folder)")
    v.add_argument("--cache", default="sumo_nets", metavar="DIR", help="cache root (default sumo_nets)")
    v.set_defaults(func=_view_cmd)


def _convert_one(path: str, out: str) -> list[dict]:
    """Convert every scenario of one file; one row per scenario (or one failure row)."""
    from ..scenario import ScenarioError, load_all
    from .convert import convert

    try:
        scenarios = load_all([path])
    except ScenarioError as e:
        return [{"scenario": Path(path).name, "error": str(e)}]
    except Exception as e:  # noqa: BLE001 - a reader's unexpected failure is this file's, not the batch's
        return [{"scenario": Path(path).name, "error": f"{path}: {type(e).__name__}: {' '.join(str(e).split())}"}]
    rows = []
    for sc in scenarios:
        t = time.perf_counter()
        try:
            c = convert(sc, out)
        except Exception as e:  # one scenario failing must not stop the batch; the reason is reported
            msg = " ".join(str(e).split()) or type(e).__name__
            rows.append({"scenario": sc.scenario_id, "error": msg if path in msg else f"{path}: {msg}"})
            continue
        r = c.report
        rows.append({"scenario": sc.scenario_id, "lanes": r["car_lanes"], "edges": r["edges"],
                     "junctions": r["junctions"], "connections": r["connections"],
                     "routed": r["vehicles_routed"], "moving": r["vehicles_moving"],
                     "ego": "yes" if r["ego_routed"] else "no", "seconds": time.perf_counter() - t})
    return rows


def _convert_cmd(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..scenario import ScenarioError, find_scenario_files

    try:
        files = find_scenario_files(args.paths)
    except ScenarioError as e:
        print(f"srpl-sumo convert: {e}", file=sys.stderr)
        return 2
    if not files:
        print("srpl-sumo convert: no scenario files found", file=sys.stderr)
        return 2
    rows: list[dict] = []
    bar = tqdm(total=len(files), desc="convert", unit="file", file=sys.stderr)
    if args.jobs == 1:
        for f in files:
            rows.extend(_convert_one(str(f), args.out))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = {pool.submit(_convert_one, str(f), args.out): f for f in files}
            for fut in as_completed(futures):
                try:
                    rows.extend(fut.result())
                except Exception as e:  # noqa: BLE001 - a worker that died takes only its file with it
                    rows.append({"scenario": Path(futures[fut]).name,
                                 "error": f"{futures[fut]}: {type(e).__name__}: {' '.join(str(e).split())}"})
                bar.update()
    bar.close()
    print(format_summary(rows))
    return 1 if any("error" in r for r in rows) else 0


def format_summary(rows: list[dict]) -> str:
    cols = ("scenario", "lanes", "edges", "junctions", "connections", "routed", "moving", "ego", "seconds")
    ok = sorted((r for r in rows if "error" not in r), key=lambda r: str(r["scenario"]))
    table = [cols] + [tuple(f"{r[c]:.2f}" if c == "seconds" else str(r[c]) for c in cols) for r in ok]
    widths = [max(len(row[i]) for row in table) for i in range(len(cols))]
    lines = ["  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(row, widths)))
             for row in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    failed = [r for r in rows if "error" in r]
    lines.append(f"{len(ok)} converted, {len(failed)} failed")
    lines.extend(f"FAILED {r['error']}" for r in failed)
    return "\n".join(lines)


def _view_cmd(args: argparse.Namespace) -> int:
    from ..scenario import ScenarioError, load
    from .convert import convert
    from .inspect import write_view

    try:
        sc = load(args.scenario)
    except ScenarioError as e:
        print(f"srpl-sumo view: {e}", file=sys.stderr)
        return 2
    try:
        c = convert(sc, args.cache)
    except Exception as e:  # reported in one line, not as a traceback
        print(f"srpl-sumo view: {args.scenario}: {' '.join(str(e).split())}", file=sys.stderr)
        return 1
    paths = write_view(sc, c, Path(args.out) if args.out else c.directory)
    for p in paths.values():
        print(p)
    return 0
