"""Observation agreement with MetaDrive 0.4.3 along the replayed logged drive, both simulators in one run.

MetaDrive: ScenarioEnv with ReplayEgoCarPolicy and replayed traffic (`md_observation_side.py`, in the peer
venv). Here: `task_config("metadrive", ego_control="log_replay")`, traffic="replay", observation="metadrive";
no spawn filter (MetaDrive skips it when the ego replays). Both observe at the same ego pose: this env's
observation function is evaluated at the pose MetaDrive observed from (MetaDrive's frame is the data's,
shifted by its first ego position), with this env's traffic frame of that step. Per block (side detector,
ego state, navigation, lidar): the share of entries within 0.02 of MetaDrive's, per scene and over all;
per entry the share too, so the rest can be explained. Writes a CSV of both.

Scenes in any format the package reads (`--scenarios`, files or folders): ScenarioNet pickles are linked as
they are; any other format (GPUDrive JSON, WOMD TFRecord) is written as a ScenarioNet pickle with the
package's writer (`srpl_sumo.scenario.write_scenarionet`) into a temporary folder, and both simulators read
that pickle (GPUDrive's map types renamed to MetaDrive's first: `srpl_sumo.scenario.export.METADRIVE_KINDS`). Each scene gets its own folder with the dataset summary MetaDrive's loader needs (file name ->
the pickle's `metadata`, and an empty mapping: `../shared/tools/metadrive_peer/mksummary.py`).

    python benchmarks/peers/md_observation.py [--peer PATH] [--scenarios PATH ...] [--limit N]
        [--csv reports/md_observation.csv]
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

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
DATA = [SHARED / "scenarios" / "womd_scenarionet", SHARED / "scenarios" / "nuscenes_scenarionet",
        SHARED / "scenarios_extra" / "womd_scenarionet_20s", SHARED / "scenarios" / "womd_gpudrive",
        SHARED / "scenarios_extra" / "womd_gpudrive"]
TOLERANCE = 0.02


def stage_scenes(paths: list[str], tmp: Path, limit: int | None) -> list[tuple[str, Path]]:
    """(scene name, ScenarioNet pickle) per scenario file, each in its own folder with MetaDrive's dataset
    summary; files that cannot be read are reported in one line each and left out."""
    import pickle

    from srpl_sumo.scenario import ScenarioError, find_scenario_files, load
    from srpl_sumo.scenario.safe_pickle import restricted_load
    from srpl_sumo.scenario.scenarionet import (
        MAPPING_FILE,
        SUMMARY_FILE,
        scenario_to_dict,
        scenarionet_file_name,
        write_scenarionet,
    )
    from srpl_sumo.utils.io import atomic_write_bytes

    out: list[tuple[str, Path]] = []
    for i, f in enumerate(find_scenario_files(paths)[:limit]):
        folder = tmp / f"scene_{i:03d}"
        folder.mkdir()
        try:
            scenario = load(f)
            first = int(np.flatnonzero(scenario.ego.valid)[0]) if scenario.ego.valid.any() else -1
            if first != 0:  # MetaDrive starts every scene at step 0, its replayed ego then at an invalid pose
                print(f"{f}: tracks[{scenario.ego_id}].state.valid: ego enters at step {first}, not compared",
                      file=sys.stderr)
                continue
            if f.name.startswith("sd_") and f.suffix == ".pkl":  # ScenarioNet already: MetaDrive reads it as it is
                target = folder / f.name
                target.symlink_to(f.resolve())
                metadata = restricted_load(f)["metadata"]
            else:
                from srpl_sumo.scenario.export import metadrive_kinds

                scenario = metadrive_kinds(scenario)
                target = folder / scenarionet_file_name(scenario)
                write_scenarionet(scenario, target)
                metadata = scenario_to_dict(scenario)["metadata"]
        except (ScenarioError, OSError, KeyError, TypeError) as e:
            print(f"{f}: not staged: {e}", file=sys.stderr)
            continue
        atomic_write_bytes(folder / SUMMARY_FILE, pickle.dumps({target.name: metadata}, protocol=4))
        atomic_write_bytes(folder / MAPPING_FILE, pickle.dumps({target.name: ""}, protocol=4))
        out.append((f.name, target))
    return out


def run_metadrive(peer: str, scenes: list[tuple[str, Path]], tmp: Path) -> dict[str, dict]:
    """MetaDrive's observations and poses per scene name (scenes that failed are missing, their error printed)."""
    job_scenes = [{"key": name, "folder": str(target.parent), "max_steps": 400, "out": str(tmp / f"md_{i:03d}.npz")}
                  for i, (name, target) in enumerate(scenes)]
    job = tmp / "job.json"
    job.write_text(json.dumps({"scenes": job_scenes}))
    proc = subprocess.run([peer, str(Path(__file__).with_name("md_observation_side.py")), str(job)],
                          capture_output=True, text=True, check=False)
    outs = {item["key"]: item["out"] for item in job_scenes}
    out = {}
    for line in proc.stdout.splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            if "error" in r:
                print(f"{r['key']}: MetaDrive: {r['error']}", file=sys.stderr)
                continue
            d = np.load(outs[r["key"]])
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
                                         frame.corners, frame.kind, frame.rows))
            s = env.ego.state
            gaps.append(float(np.hypot(s.x - x - shift[0], s.y - y - shift[1])))
    finally:
        env.close()
    return np.asarray(rows), np.asarray(gaps)


def compare(scenes: list[tuple[str, Path]], md: dict[str, dict], cache_root: str) -> list[dict]:
    """Per scene: both observations, which entries agree, the share per block; one printed row each."""
    from srpl_sumo.env.metadrive_obs import BLOCKS

    rows = []
    print(f"{'scene':<52} {'steps':>5} {'gap m':>6} " + " ".join(f"{b:>13}" for b in BLOCKS))
    for name, target in scenes:
        if name not in md:
            print(f"{name[:52]:<52} MetaDrive gave no result")
            continue
        try:
            here, gaps = observe_here(target, md[name], cache_root)
        except (ValueError, RuntimeError, OSError) as e:
            print(f"{name[:52]:<52} here: {e}")
            continue
        theirs = md[name]["obs"].astype(np.float32)
        ok = np.abs(here - theirs) <= TOLERANCE + 1e-6
        shares = {b: float(ok[:, sl].mean()) for b, sl in BLOCKS.items()}
        rows.append({"scene": name, "steps": len(ok), "max_pose_gap_m": float(gaps.max()), **shares, "ok": ok,
                     "here": here, "metadrive": theirs, "step": md[name]["step"]})
        print(f"{name[:52]:<52} {len(ok):5d} {gaps.max():6.2f} " + " ".join(f"{shares[b]:13.3f}" for b in BLOCKS))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--peer", default=None, help="the MetaDrive venv's python (default: SRPL_METADRIVE_PYTHON, .peers/)")
    ap.add_argument("--scenarios", nargs="+", default=[str(d) for d in DATA],
                    help="scenario files or folders, any format the package reads (default: the ScenarioNet and GPUDrive sets)")
    ap.add_argument("--limit", type=int, default=None, help="at most this many scenes (in file order)")
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    ap.add_argument("--csv", default=str(ROOT / "reports" / "md_observation.csv"))
    ap.add_argument("--save", default=None, help="a folder for both observations per scene (.npz: here, metadrive, step)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.env.metadrive_obs import BLOCKS, OBS_DIM
    from srpl_sumo.utils.io import atomic_write_text
    from srpl_sumo.utils.peers import peer_python

    peer = str(peer_python("metadrive", args.peer))
    with tempfile.TemporaryDirectory(prefix="md_obs_") as tmp:
        scenes = stage_scenes(args.scenarios, Path(tmp), args.limit)
        if not scenes:
            print(f"{args.scenarios}: no scenario staged")
            return 1
        md = run_metadrive(peer, scenes, Path(tmp))
        rows = compare(scenes, md, args.cache_root)
    within = np.sum([r["ok"].sum(axis=0) for r in rows], axis=0) if rows else np.zeros(OBS_DIM)
    counts = sum(len(r["ok"]) for r in rows)
    if args.save:
        Path(args.save).mkdir(parents=True, exist_ok=True)
        for r in rows:
            np.savez(Path(args.save) / f"{Path(r['scene']).stem}.npz", here=r["here"], metadrive=r["metadrive"],
                     step=r["step"])
    table = rows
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
