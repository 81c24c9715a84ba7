"""The ego-response check: MetaDrive 0.4.3's ego and this project's `ego_model="metadrive"` under the same actions.

Both simulators in one run: from the logged start state of each real scene, MetaDrive's `DefaultVehicle`
(its venv, a subprocess, no traffic) and `sim.metadrive_ego.MetaDriveEgo` (forces drawn for the same
scenario index) are driven by the same constant and zero-mean random action sequences
(`metadrive_ego_runs.sequences`, MetaDrive order [steering, throttle_brake]) for 3 s. Printed: per sequence
the median position and speed error after 3 s, then over the constant and the random sequences (must show:
median position error <= 0.5 m and speed error <= 0.3 m/s), beside the paper ego's (the kinematic bicycle,
fed the same actions as [acceleration, steering]) for contrast; written: one CSV row per run.

Check scenes (none used by the fit): the ScenarioNet pickles of ../shared/scenarios/{womd,nuscenes}_scenarionet
and ../shared/scenarios_extra/womd_scenarionet_20s, the GPUDrive JSON scenes of ../shared/scenarios/womd_gpudrive and the WOMD TFRecord scene of
../shared/scenarios_extra/womd_tfrecord, and the 6 GPUDrive scenes of ../shared/scenarios_extra/womd_gpudrive after
the fit's 14 (a parked ego is screened out);
random sequences of check scene i come from seed 2000 + i (the fit's from 1000 + i).

    python benchmarks/peers/compare_metadrive.py response [--csv reports/metadrive_response.csv]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from metadrive_ego_runs import CONSTANT, FIT_DATA, FIT_SCENES, ROOT, SHARED, STEPS, build_folder, errors_at, \
    run_bicycle, run_metadrive, run_model, same_start, scene_files, sequences  # noqa: E402

CHECK_SEED = 2000
TRACES = ROOT / "runs" / "metadrive_response_traces.json"
POSITION_BOUND_M, SPEED_BOUND_MPS = 0.5, 0.3
DATA = [SHARED / "scenarios" / "womd_scenarionet", SHARED / "scenarios" / "nuscenes_scenarionet",
        SHARED / "scenarios_extra" / "womd_scenarionet_20s", SHARED / "scenarios" / "womd_gpudrive",
        SHARED / "scenarios_extra" / "womd_tfrecord"]


def drive_metadrive(peer: str, files: list[Path], steps: int) -> list[dict]:
    """MetaDrive's traces of every check sequence on every check scene, each with its scene's logged start."""
    with tempfile.TemporaryDirectory(prefix="md_ego_check_") as tmp:
        folder = Path(tmp) / "scenes"
        scenes = build_folder(files, folder, peer)
        seqs = [sequences(CHECK_SEED + i, steps) for i in range(len(scenes))]
        runs = [{"name": name, "seed": i, "actions": a.tolist()} for i, s in enumerate(seqs) for name, a in s.items()]
        traces = run_metadrive(peer, folder, len(scenes), runs)
    return [{**t, "file": scenes[t["seed"]]["file"], "start": scenes[t["seed"]]["start"],
             "actions": seqs[t["seed"]][t["name"]].tolist()} for t in traces]


def compare(traces: list[dict], steps: int) -> list[dict]:
    """One row per (scene, sequence): errors after `steps`, and whether both drew the same forces. Runs whose
    start states differ (`same_start`) are reported and left out."""
    from srpl_sumo.sim.metadrive_ego import load_fit, metadrive_vehicle_forces

    params = load_fit()
    rows = []
    for t in traces:
        if "error" in t:
            print(f"MetaDrive failed: {t['file']}: {t['name']}: {t['error']}", file=sys.stderr)
            continue
        if not same_start(t["start"], t["trace"][0]):
            print(f"left out: {t['file']}: {t['name']}: MetaDrive starts the ego at heading/speed "
                  f"{t['trace'][0][2:]}, the log's first valid step at {t['start'][2:]}", file=sys.stderr)
            continue
        model = run_model(params, t["seed"], t["start"], np.asarray(t["actions"]))
        pos, speed = errors_at(model, np.asarray(t["trace"]), steps)
        bike_pos, bike_speed = errors_at(run_bicycle(t["start"], np.asarray(t["actions"])), np.asarray(t["trace"]), steps)
        engine, brake = metadrive_vehicle_forces(t["seed"])
        rows.append({"scene": Path(t["file"]).name, "scenario_index": t["seed"], "sequence": t["name"],
                     "kind": "constant" if t["name"] in CONSTANT else "random", "position_error_m": round(pos, 4),
                     "speed_error_mps": round(speed, 4), "start_speed_mps": round(t["start"][3], 3),
                     "metadrive_speed_mps": round(t["trace"][steps][3], 3), "model_speed_mps": round(model[steps, 3], 3),
                     "bicycle_position_error_m": round(bike_pos, 4), "bicycle_speed_error_mps": round(bike_speed, 4),
                     "forces_match": abs(engine - t["max_engine_force"]) < 0.01 and abs(brake - t["max_brake_force"]) < 0.01})
    return rows


def summary(rows: list[dict]) -> tuple[str, bool]:
    """The table (Markdown) and whether the must-show holds for both kinds."""
    out = io.StringIO()
    out.write("| sequence | scenes | median position error m | median speed error m/s | max position error m | "
              "paper bicycle: median position / speed error |\n")
    out.write("|---|---|---|---|---|---|\n")
    ok = True
    groups = {name: [r for r in rows if r["sequence"] == name] for name in dict.fromkeys(r["sequence"] for r in rows)}
    groups.update({f"**all {kind}**": [r for r in rows if r["kind"] == kind] for kind in ("constant", "random")})
    for name, group in groups.items():
        if not group:
            continue
        pos = float(np.median([r["position_error_m"] for r in group]))
        speed = float(np.median([r["speed_error_mps"] for r in group]))
        if name.startswith("**"):
            ok = ok and pos <= POSITION_BOUND_M and speed <= SPEED_BOUND_MPS
        bike = [float(np.median([r[k] for r in group])) for k in ("bicycle_position_error_m", "bicycle_speed_error_mps")]
        out.write(f"| {name} | {len({r['scene'] for r in group})} | {pos:.3f} | {speed:.3f} | "
                  f"{max(r['position_error_m'] for r in group):.3f} | {bike[0]:.2f} / {bike[1]:.2f} |\n")
    return out.getvalue(), ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="compare_metadrive.py response", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--metadrive-python", "--peer", dest="peer", default=None,
                    help="the MetaDrive venv's python (else SRPL_METADRIVE_PYTHON or .peers/metadrive)")
    ap.add_argument("--data", nargs="+", default=[str(d) for d in DATA])
    ap.add_argument("--unfitted", type=int, default=6, help=f"also the N GPUDrive scenes of {FIT_DATA} after the "
                                                            f"{FIT_SCENES} the fit uses")
    ap.add_argument("--steps", type=int, default=STEPS, help="errors after this many 0.1 s steps (30 = 3 s)")
    ap.add_argument("--csv", default=str(ROOT / "reports" / "metadrive_response.csv"))
    ap.add_argument("--reuse", action="store_true", help=f"re-score the MetaDrive traces kept at {TRACES} (no "
                                                         "MetaDrive run: for a refitted model only)")
    args = ap.parse_args(argv)
    from srpl_sumo.utils.io import atomic_write_json, atomic_write_text
    from srpl_sumo.utils.peers import peer_python

    if args.reuse:
        traces = json.loads(TRACES.read_text())
    else:
        files = [f for pattern in ("sd_*.pkl", "*.json", "*.tfrecord") for f in scene_files(args.data, pattern, None)]
        files += scene_files([str(FIT_DATA)], "*.json", args.unfitted, skip=FIT_SCENES) if args.unfitted else []
        if not files:
            print(f"{args.data}: no scenes")
            return 1
        traces = drive_metadrive(str(peer_python("metadrive", args.peer)), files, args.steps)
        atomic_write_json(TRACES, traces)
    rows = compare(traces, args.steps)
    if not rows:
        print("no run came back from MetaDrive")
        return 1
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(args.csv, buf.getvalue())
    table, ok = summary(rows)
    print(table)
    matched = sum(r["forces_match"] for r in rows)
    print(f"scenes {len({r['scene'] for r in rows})}, runs {len(rows)}; engine/brake forces drawn alike in "
          f"{matched}/{len(rows)} runs; must show (median position <= {POSITION_BOUND_M} m and speed <= "
          f"{SPEED_BOUND_MPS} m/s after {args.steps / 10:g} s, constant and random): {'PASS' if ok else 'FAIL'}")
    print(f"wrote {args.csv}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
