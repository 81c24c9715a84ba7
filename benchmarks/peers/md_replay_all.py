"""Every real scene exported, then loaded and replayed to its end by MetaDrive 0.4.3 (issue 26, item 2).

Exports ../shared/scenarios and ../shared/scenarios_extra (or --data PATH...) with `srpl-sumo export` into
one ScenarioNet folder, then runs `metadrive_replay_side.py` in the MetaDrive venv (a subprocess, an argument
list): one ScenarioEnv over the folder, the logged ego replayed (ReplayEgoCarPolicy) through every logged step.
Prints the counts (files read, scenes exported, refused with reasons, loaded, replayed to the ego's last
logged step, largest end-position error) and writes the per-scene rows to --csv.

    python benchmarks/peers/md_replay_all.py --metadrive-python PATH --out runs/md_export --csv reports/md_replay.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
SIDE = Path(__file__).with_name("metadrive_replay_side.py")


def export(paths: list[str], out: Path) -> dict:
    from srpl_sumo.scenario.export import export_scenarios
    from srpl_sumo.scenario.io import iter_scenarios

    report = export_scenarios(iter_scenarios(paths), out, on_refusal=lambda line: print(f"refused: {line}"))
    return {"written": report.written, "refused": report.refused}


def replay(peer: Path, folder: Path) -> tuple[list[dict], str]:
    proc = subprocess.run([str(peer), str(SIDE), str(folder)], capture_output=True, text=True, check=False)
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    return rows, "" if proc.returncode == 0 else proc.stderr[-2000:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="+", default=[str(SHARED / "scenarios"), str(SHARED / "scenarios_extra")])
    ap.add_argument("--out", required=True, type=Path, help="the exported ScenarioNet folder")
    ap.add_argument("--metadrive-python", default=None, help="the MetaDrive venv's python (or SRPL_METADRIVE_PYTHON)")
    ap.add_argument("--csv", type=Path, default=None)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.scenario.io import find_scenario_files
    from srpl_sumo.utils.peers import peer_python

    peer = peer_python("metadrive", args.metadrive_python)
    files = find_scenario_files(args.data)
    done = export(args.data, args.out)
    rows, failure = replay(peer, args.out)
    by_file = {r["file"]: r for r in rows}
    loaded = [r for r in rows if "error" not in r]
    to_end = [r for r in loaded if r["steps_replayed"] == r["ego_last_valid_step"] and r["end_error_m"] < 0.5]
    for w in done["written"]:
        r = by_file.get(w["file"], {"error": "MetaDrive printed no row"})
        w.update({k: r.get(k) for k in ("steps_replayed", "ego_last_valid_step", "first_end", "end_error_m",
                                          "route_completion", "error")})
        if r.get("error"):
            print(f"MetaDrive refused {w['source']}: {r['error']}")
    trimmed = [w for w in done["written"] if w["first_step"]]
    print(f"files read {len(files)}; scenes exported {len(done['written'])} (of them {len(trimmed)} start at the "
          f"ego's first logged step); refused by export {len(done['refused'])}")
    print(f"MetaDrive loaded {len(loaded)}/{len(done['written'])}; replayed to the ego's last logged step with the "
          f"ego within 0.5 m of its logged end {len(to_end)}/{len(done['written'])}; largest end error "
          f"{max((r['end_error_m'] for r in loaded), default=float('nan')):.3f} m")
    if failure:
        print(f"MetaDrive side exited non-zero: {failure}", file=sys.stderr)
    if args.csv:
        from srpl_sumo.utils.io import atomic_write

        keys = list(done["written"][0]) if done["written"] else ["file"]

        def write(p: Path) -> None:
            with open(p, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=keys)
                w.writeheader()
                w.writerows(done["written"])

        atomic_write(args.csv, write)
    ok = len(to_end) == len(done["written"]) and not done["refused"]
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
