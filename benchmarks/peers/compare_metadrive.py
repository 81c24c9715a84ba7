"""Side by side with MetaDrive 0.4.3 ScenarioEnv: the same ScenarioNet files, the same policies, rules="metadrive".

Policies: the Expert (MetaDrive's ReplayEgoCarPolicy; log replay here), `straight` (no steering, constant
throttle) and `drift` (the same with a small constant steer to the left). Per episode it prints outcome,
route completion (RC), length and reward on both sides, then the agreement: the share of episodes whose
success and out-of-road flags agree, and the share whose RC is within 0.1.

MetaDrive runs in its own venv (../shared/tools/metadrive_peer/setup.sh .peers/metadrive) as a subprocess with an
argument list (no shell); its Python is `--metadrive-python`, else $SRPL_METADRIVE_PYTHON, else the git-ignored
.peers/metadrive/venv. The ScenarioNet files are linked one per temporary folder (MetaDrive needs a
dataset summary beside them; ../shared stays untouched).

    python benchmarks/peers/compare_metadrive.py [--metadrive-python PATH]               # episode outcomes (below)
    python benchmarks/peers/compare_metadrive.py observation [--metadrive-python PATH]   # per-block observation agreement
    python benchmarks/peers/compare_metadrive.py response     # ego response to scripted actions (metadrive_response.py)
    python benchmarks/peers/compare_metadrive.py replay --out DIR     # export every scene, MetaDrive replays each (md_replay_all.py)
    python benchmarks/peers/compare_metadrive.py transfer --policy FILE --scenarios DIR   # a policy in both simulators
    python benchmarks/peers/compare_metadrive.py learning --scenarios DIR --seeds 0 1     # one learner in both (md_transfer.py)
    python benchmarks/peers/compare_metadrive.py contact --policy FILE --scenarios F...  # step traces, vehicle_contact on/off
    python benchmarks/peers/compare_metadrive.py obs-trace --policy FILE --scenarios F...  # where a policy's runs part
"""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
MKSUMMARY = SHARED / "tools" / "metadrive_peer" / "mksummary.py"
THROTTLE, DRIFT_STEER = 0.3, 0.05
SUBCOMMANDS = {"observation": ("md_observation", False), "response": ("metadrive_response", False),
               "replay": ("md_replay_all", False), "transfer": ("md_transfer", True), "learning": ("md_transfer", True),
               "contact": ("md_contact_trace", False), "obs-trace": ("md_obs_trace", False)}
"""`compare_metadrive.py NAME ...` runs the check in benchmarks/MODULE.py: its `main(argv)`, argv with NAME when the
module has several subcommands."""
# MetaDrive's action is [steering, throttle]; this env's is [acceleration, steering]
ACTIONS_MD = {"straight": [0.0, THROTTLE], "drift": [DRIFT_STEER, THROTTLE]}
ACTIONS_HERE = {"straight": [THROTTLE, 0.0], "drift": [THROTTLE, DRIFT_STEER]}


def md_weights(w, reward) -> dict:
    """MetaDrive config entries set to what rules="metadrive" uses (the study's weights)."""
    return {"success_reward": w.success_reward, "out_of_road_penalty": w.out_of_road_penalty,
            "on_lane_line_penalty": w.on_lane_line_penalty, "crash_vehicle_penalty": w.crash_vehicle_penalty,
            "crash_object_penalty": w.crash_object_penalty, "crash_human_penalty": w.crash_human_penalty,
            "driving_reward": w.driving_reward, "steering_range_penalty": w.steering_range_penalty,
            "heading_penalty": w.heading_penalty, "lateral_penalty": w.lateral_penalty,
            "max_lateral_dist": w.max_lateral_dist_m, "no_negative_reward": w.no_negative_reward,
            "relax_out_of_road_done": w.relax_out_of_road_done, "crash_vehicle_cost": reward.crash_cost,
            "crash_object_cost": reward.crash_cost, "crash_human_cost": reward.crash_cost,
            "out_of_road_cost": reward.out_of_road_cost}


def outcome_of(r: dict) -> str:
    """MetaDrive's done_function order: success, out of road, crash, time out."""
    return "success" if r["success"] else "out_of_road" if r["out_of_road"] else "time_out"


def run_here(files: list[Path], policies: list[str], traffic: str, cache_root: str) -> tuple[dict, dict]:
    from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv

    rows, horizons = {}, {}
    for policy in policies:
        cfg = DrivingConfig(rules="metadrive", ego_control="log_replay" if policy == "expert" else "policy")
        env = ScenarioDrivingEnv(scenarios=[str(f) for f in files], traffic=traffic, sampling="sequential",
                                 config=cfg, cache_root=cache_root)
        action = np.asarray(ACTIONS_HERE.get(policy, [0.0, 0.0]), np.float32)
        for i, f in enumerate(files):
            env.reset(seed=0, options={"scenario_index": i})
            horizons[f.name] = env.prep.horizon_steps
            done, info = False, {}
            while not done:
                _, _, term, trunc, info = env.step(action)
                done = term or trunc
            e = info["episode_summary"]
            rows[(f.name, policy)] = {"outcome": e["outcome"], "route_completion": e["route_completion"],
                                      "length": e["length"], "reward": e["reward"], "cost": e["cost"]}
        env.close()
    return rows, horizons


def run_metadrive(peer: str, files: list[Path], policies: list[str], horizons: dict, reactive: bool,
                  tmp: Path) -> dict:
    from srpl_sumo.env import DrivingConfig

    cfg = DrivingConfig(rules="metadrive")
    episodes = []
    for f in files:
        folder = tmp / f.stem
        folder.mkdir()
        (folder / f.name).symlink_to(f.resolve())
        subprocess.run([peer, str(MKSUMMARY), str(folder)], check=True, capture_output=True)
        episodes += [{"key": f.name, "policy": p, "folder": str(folder), "horizon": horizons[f.name]} for p in policies]
    job = tmp / "job.json"
    job.write_text(json.dumps({"episodes": episodes, "reactive": reactive, "actions": ACTIONS_MD,
                               "weights": md_weights(cfg.metadrive, cfg.reward)}))
    proc = subprocess.run([peer, str(Path(__file__).with_name("metadrive_side.py")), str(job)],
                          capture_output=True, text=True, check=False)  # a failed run still returns its episodes
    rows = {}
    for line in proc.stdout.splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            rows[(r["key"], r["policy"])] = {**r, "outcome": outcome_of(r)}
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
    return rows


def main() -> int:
    if sys.argv[1:2] and sys.argv[1] in SUBCOMMANDS:  # each check lives in its own script beside this one
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        name, keeps_name = SUBCOMMANDS[sys.argv[1]]
        return importlib.import_module(name).main(sys.argv[1 if keeps_name else 2:])
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--metadrive-python", "--peer", dest="peer", metavar="PATH", default=None,
                    help="the MetaDrive venv's python (default: $SRPL_METADRIVE_PYTHON, else .peers/metadrive/venv)")
    ap.add_argument("--data", nargs="+", default=[str(SHARED / "scenarios" / "womd_scenarionet"),
                                                  str(SHARED / "scenarios" / "nuscenes_scenarionet")])
    ap.add_argument("--policies", nargs="+", default=["expert", "straight", "drift"])
    ap.add_argument("--traffic", default="replay", choices=("replay", "reactive"))
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from srpl_sumo.utils.peers import peer_python

    try:
        args.peer = str(peer_python("metadrive", args.peer))
    except FileNotFoundError as exc:
        print(f"compare_metadrive: {exc}", file=sys.stderr)
        return 2
    files = sorted(f for d in args.data for f in Path(d).glob("sd_*.pkl"))
    if not files:
        print(f"{args.data}: no ScenarioNet files (sd_*.pkl)")
        return 1
    here, horizons = run_here(files, args.policies, args.traffic, args.cache_root)
    with tempfile.TemporaryDirectory(prefix="md_compare_") as tmp:
        md = run_metadrive(args.peer, files, args.policies, horizons, args.traffic == "reactive", Path(tmp))
    print(f"{'scenario':<44} {'policy':<8} {'MetaDrive':<12} {'here':<12} {'RC md':>6} {'RC here':>7} "
          f"{'len md':>6} {'len':>5} {'R md':>7} {'R here':>7}")
    agree = rc_ok = n = 0
    for key in sorted(here, key=lambda k: (k[1], k[0])):
        h, m = here[key], md.get(key)
        if m is None:
            print(f"{key[0][:44]:<44} {key[1]:<8} MetaDrive gave no result")
            continue
        n += 1
        same = (h["outcome"] == "success") == m["success"] and (h["outcome"] == "out_of_road") == (
            m["outcome"] == "out_of_road")
        close = abs(h["route_completion"] - m["route_completion"]) <= 0.1
        agree += same
        rc_ok += close
        print(f"{key[0][:44]:<44} {key[1]:<8} {m['outcome']:<12} {h['outcome']:<12} {m['route_completion']:6.3f} "
              f"{h['route_completion']:7.3f} {m['length']:6d} {h['length']:5d} {m['reward']:7.1f} {h['reward']:7.1f}"
              f"{'' if same else '  outcome differs'}{'' if close else '  RC differs'}")
    if n:
        print(f"\nepisodes {n}: success/out-of-road agree {agree}/{n} = {agree / n:.2f}; "
              f"RC within 0.1 {rc_ok}/{n} = {rc_ok / n:.2f} (traffic {args.traffic})")
    return 0 if n else 1


if __name__ == "__main__":
    raise SystemExit(main())
