"""Observation agreement with MetaDrive 0.4.3 along the replayed logged drive, both simulators in one run.

MetaDrive: ScenarioEnv with ReplayEgoCarPolicy and replayed traffic (`md_observation_side.py`, in the peer
venv). Here: `task_config("metadrive", ego_control="log_replay")`, traffic="replay", observation="metadrive";
no spawn filter (MetaDrive skips it when the ego replays). Both observe at the same ego pose: this env's
observation function is evaluated at the pose MetaDrive observed from (MetaDrive's frame is the data's,
shifted by its first ego position), with this env's traffic frame of that step. Per block (side detector,
ego state, navigation, lidar): the share of entries within 0.02 of MetaDrive's, per scene and over all;
per entry the share too, so the rest can be explained. Writes a CSV of both.

    python benchmarks/md_observation.py [--peer PATH] [--csv reports/md_observation.csv]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
MKSUMMARY = SHARED / "tools" / "metadrive_peer" / "mksummary.py"
DATA = [SHARED / "scenarios" / "womd_scenarionet", SHARED / "scenarios" / "nuscenes_scenarionet",
        SHARED / "scenarios_extra" / "womd_scenarionet_20s"]
TOLERANCE = 0.02


def run_metadrive(peer: str, files: list[Path], tmp: Path) -> dict[str, dict]:
    """MetaDrive's observations and poses per file name (files that failed are missing, their error printed)."""
    scenes = []
    for f in files:
        folder = tmp / f.stem
        folder.mkdir()
        (folder / f.name).symlink_to(f.resolve())
        subprocess.run([peer, str(MKSUMMARY), str(folder)], check=True, capture_output=True)
        scenes.append({"key": f.name, "folder": str(folder), "max_steps": 400, "out": str(tmp / f"{f.stem}.npz")})
    job = tmp / "job.json"
    job.write_text(json.dumps({"scenes": scenes}))
    proc = subprocess.run([peer, str(Path(__file__).with_name("md_observation_side.py")), str(job)],
                          capture_output=True, text=True, check=False)
    out = {}
    for line in proc.stdout.splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            if "error" in r:
                print(f"{r['key']}: MetaDrive: {r['error']}", file=sys.stderr)
                continue
            d = np.load(tmp / f"{Path(r['key']).stem}.npz")
            out[r["key"]] = {k: d[k] for k in d.files}
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
    return out


def observe_here(f: Path, md: dict, cache_root: str) -> tuple[np.ndarray, np.ndarray]:
    """This env's observations (K, 161) at MetaDrive's poses, and the pose gap (K,) to this env's replayed ego."""
    from srpl_sumo.env import ScenarioDrivingEnv
    from srpl_sumo.env.config import task_config

    cfg = task_config("metadrive", ego_control="log_replay", spawn_filter=False)
    env = ScenarioDrivingEnv(scenarios=[str(f)], traffic="replay", config=cfg, cache_root=cache_root)
    try:
        env.reset(seed=0, options={"scenario_index": 0})
        prep, observer = env.prep, env.prep.metadrive_observation
        shift = prep.ego_log[0, :2] - md["pose"][0, :2]  # MetaDrive's frame: the data's, less the first ego position
        rows, gaps = [], []
        for k, step in enumerate(md["step"]):
            while env.ep.t < step:
                env.step(np.zeros(2, np.float32))
            x, y, h, v, h_prev, steer = md["pose"][k]
            frame = env.traffic.frame(prep.first_step + int(step))
            rows.append(observer.observe(x + shift[0], y + shift[1], h, v, steer, (0.0, 0.0), h_prev,
                                         frame.corners, frame.kind))
            s = env.ego.state
            gaps.append(float(np.hypot(s.x - x - shift[0], s.y - y - shift[1])))
    finally:
        env.close()
    return np.asarray(rows), np.asarray(gaps)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--peer", default=None, help="the MetaDrive venv's python (default: SRPL_METADRIVE_PYTHON, .peers/)")
    ap.add_argument("--data", nargs="+", default=[str(d) for d in DATA])
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    ap.add_argument("--csv", default=str(ROOT / "reports" / "md_observation.csv"))
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.env.metadrive_obs import BLOCKS, OBS_DIM
    from srpl_sumo.utils.io import atomic_write_text
    from srpl_sumo.utils.peers import peer_python

    peer = str(peer_python("metadrive", args.peer))
    files = sorted(f for d in args.data for f in Path(d).glob("sd_*.pkl"))
    if not files:
        print(f"{args.data}: no ScenarioNet files (sd_*.pkl)")
        return 1
    with tempfile.TemporaryDirectory(prefix="md_obs_") as tmp:
        md = run_metadrive(peer, files, Path(tmp))
    within, counts, table = np.zeros(OBS_DIM), 0, []
    print(f"{'scene':<52} {'steps':>5} {'gap m':>6} " + " ".join(f"{b:>13}" for b in BLOCKS))
    for f in files:
        if f.name not in md:
            print(f"{f.name[:52]:<52} MetaDrive gave no result")
            continue
        try:
            here, gaps = observe_here(f, md[f.name], args.cache_root)
        except (ValueError, RuntimeError, OSError) as e:
            print(f"{f.name[:52]:<52} here: {e}")
            continue
        ok = np.abs(here - md[f.name]["obs"].astype(np.float32)) <= TOLERANCE + 1e-6
        within += ok.sum(axis=0)
        counts += len(ok)
        shares = {b: float(ok[:, sl].mean()) for b, sl in BLOCKS.items()}
        table.append({"scene": f.name, "steps": len(ok), "max_pose_gap_m": float(gaps.max()), **shares})
        print(f"{f.name[:52]:<52} {len(ok):5d} {gaps.max():6.2f} " + " ".join(f"{shares[b]:13.3f}" for b in BLOCKS))
    if not counts:
        return 1
    total = {b: float(within[sl].sum() / (counts * (sl.stop - sl.start))) for b, sl in BLOCKS.items()}
    print(f"{'all (' + str(len(table)) + ' scenes)':<52} {counts:5d} {'':>6} " + " ".join(f"{total[b]:13.3f}" for b in BLOCKS))
    worst = np.argsort(within)[:12]
    print("least agreeing entries: " + ", ".join(f"{i}:{within[i] / counts:.2f}" for i in worst))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["scene", "steps", "max_pose_gap_m", *BLOCKS])
    for r in table:
        w.writerow([r["scene"], r["steps"], f"{r['max_pose_gap_m']:.3f}", *(f"{r[b]:.4f}" for b in BLOCKS)])
    w.writerow(["all", counts, "", *(f"{total[b]:.4f}" for b in BLOCKS)])
    w.writerow([])
    w.writerow(["entry", "share_within_0.02"])
    for i in range(OBS_DIM):
        w.writerow([i, f"{within[i] / counts:.4f}"])
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(args.csv), buf.getvalue())
    print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
