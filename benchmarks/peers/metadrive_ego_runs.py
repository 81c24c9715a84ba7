"""What the ego-response fit and check share: the scene sets, the action sequences, MetaDrive's side of a run
and this project's model driven by the same actions from the same logged start state.

Scenes: ScenarioNet pickles go to MetaDrive as they are (linked); GPUDrive JSON scenes are read by this
project and written as ScenarioNet pickles (`write_scenarionet`), so both simulators start from the same
logged ego. The MetaDrive seed of a scene is its index in its folder (MetaDrive's scenario index), and the
model draws its forces from that same index.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
MKSUMMARY = SHARED / "tools" / "metadrive_peer" / "mksummary.py"
SIDE = Path(__file__).with_name("metadrive_ego_side.py")
STEPS = 30
"""3 s at 0.1 s a step."""
FIT_DATA = SHARED / "scenarios_extra" / "womd_gpudrive"
FIT_SCENES = 14
"""The fit uses the first 14 GPUDrive JSON scenes of FIT_DATA; the check may use the ones after them."""

CONSTANT = {  # MetaDrive order: [steering, throttle_brake]
    "throttle+1.0": (0.0, 1.0), "throttle+0.5": (0.0, 0.5), "throttle+0.2": (0.0, 0.2), "coast": (0.0, 0.0),
    "brake-0.2": (0.0, -0.2), "brake-0.5": (0.0, -0.5), "brake-1.0": (0.0, -1.0),
    "left0.1_throttle0.3": (0.1, 0.3), "right0.3_throttle0.1": (-0.3, 0.1), "left1.0_throttle0.2": (1.0, 0.2),
    "right0.05_coast": (-0.05, 0.0), "left0.5_brake0.3": (0.5, -0.3),
}
RANDOM = ("random_iid0.3", "random_iid0.6", "random_ar0.9")
"""Zero-mean random sequences: i.i.d. N(0, 0.3) and N(0, 0.6) per step and entry (clipped to [-1, 1]), and
an AR(1) with rho 0.9 and stationary std 0.5 (a slowly wandering driver)."""


def sequences(seed: int, steps: int = STEPS) -> dict[str, np.ndarray]:
    """Every action sequence ((steps, 2), MetaDrive order) for one scene; random ones drawn from `seed`."""
    rng = np.random.default_rng(seed)
    out = {name: np.tile(np.asarray(a, float), (steps, 1)) for name, a in CONSTANT.items()}
    out["random_iid0.3"] = rng.normal(0.0, 0.3, (steps, 2))
    out["random_iid0.6"] = rng.normal(0.0, 0.6, (steps, 2))
    ar = np.zeros((steps, 2))
    x = rng.normal(0.0, 0.5, 2)
    for t in range(steps):
        x = 0.9 * x + rng.normal(0.0, 0.5 * np.sqrt(1 - 0.81), 2)
        ar[t] = x
    out["random_ar0.9"] = ar
    return {k: np.clip(v, -1.0, 1.0).round(4) for k, v in out.items()}


def scene_files(folders: list[str], pattern: str, limit: int | None, skip: int = 0) -> list[Path]:
    files = sorted(f for d in folders for f in Path(d).glob(pattern))
    return files[skip:][:limit] if limit else files[skip:]


def build_folder(files: list[Path], dest: Path, peer: str) -> list[dict]:
    """A ScenarioNet dataset folder for MetaDrive; per scene (in MetaDrive's seed order) the file, the
    scenario, and its logged start state. Unreadable or parked-ego scenes are reported and left out."""
    from srpl_sumo.env.prepare import ego_log
    from srpl_sumo.scenario import load, write_scenarionet
    from srpl_sumo.scenario.scenarionet import scenarionet_file_name
    from srpl_sumo.scenario.validate import screen_reason

    dest.mkdir(parents=True, exist_ok=True)
    named = {}
    for f in files:
        try:
            scenario = load(f)
            reason = screen_reason(scenario)
            if reason is not None:
                print(f"skipped: {reason}", file=sys.stderr)
                continue
            if f.suffix == ".pkl":
                name = f.name
                (dest / name).symlink_to(f.resolve())
            else:
                name = scenarionet_file_name(scenario)
                write_scenarionet(scenario, dest / name)
            log, _ = ego_log(scenario)
            named[name] = {"file": str(f), "scenario": scenario, "start": log[0].tolist()}
        except (ValueError, OSError) as e:
            print(f"skipped: {f}: {e}", file=sys.stderr)
    subprocess.run([peer, str(MKSUMMARY), str(dest)], check=True, capture_output=True)
    return [named[k] for k in sorted(named)]  # mksummary's order = MetaDrive's scenario index


def run_metadrive(peer: str, folder: Path, num_scenarios: int, runs: list[dict]) -> list[dict]:
    """MetaDrive's traces for `runs` ({name, seed, actions}); failed runs come back with an `error`."""
    job = folder.parent / f"{folder.name}_job.json"
    job.write_text(json.dumps({"folder": str(folder), "num_scenarios": num_scenarios, "runs": runs}))
    proc = subprocess.run([peer, str(SIDE), str(job)], capture_output=True, text=True, check=False)
    out = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or len(out) < len(runs):
        print(proc.stderr[-3000:], file=sys.stderr)
    return out


def run_model(params, index: int, start: list[float], actions: np.ndarray) -> np.ndarray:
    """This project's MetaDrive ego from the logged start state: (steps + 1, 4) x, y, heading, speed."""
    from srpl_sumo.sim.ego import EgoState
    from srpl_sumo.sim.metadrive_ego import MetaDriveEgo

    x, y, h, v = start
    ego = MetaDriveEgo(params, EgoState(x, y, h, v), scenario_index=index)
    rows = [[x, y, h, v]]
    for a in actions:
        s = ego.step(a)
        rows.append([s.x, s.y, s.heading, s.speed_mps])
    return np.asarray(rows)


def run_bicycle(start: list[float], actions: np.ndarray) -> np.ndarray:
    """This project's paper ego (kinematic bicycle, +3 / -6 m/s^2) under the same MetaDrive actions, for contrast."""
    from srpl_sumo.sim.ego import BicycleModel, EgoParams, EgoState

    x, y, h, v = start
    ego = BicycleModel(EgoParams(), EgoState(x, y, h, min(v, EgoParams().max_speed_mps)))
    rows = [[x, y, h, v]]
    for steer, pedal in actions:
        s = ego.step(np.array((pedal, steer)))
        rows.append([s.x, s.y, s.heading, s.speed_mps])
    return np.asarray(rows)


def displacement(trace: np.ndarray) -> np.ndarray:
    """Positions relative to the start: MetaDrive moves a ScenarioNet map so that the map sits near its origin
    (a translation; headings are kept), so the two sides are compared by displacement from the same start."""
    return trace[:, :2] - trace[:1, :2]


def errors_at(model: np.ndarray, md: np.ndarray, step: int) -> tuple[float, float]:
    """Position error (m) and absolute speed error (m/s) at `step`."""
    return float(np.hypot(*(displacement(model)[step] - displacement(md)[step]))), float(abs(model[step, 3] - md[step, 3]))


def same_start(start: list[float], md_first: list[float]) -> bool:
    """Both simulators start the ego alike (heading within 0.01 rad, speed within 0.1 m/s). Not so when the log's
    first valid step is not its step 0: MetaDrive then spawns the ego from step 0's (invalid) state."""
    dh = (start[2] - md_first[2] + np.pi) % (2 * np.pi) - np.pi
    return abs(dh) < 0.01 and abs(start[3] - md_first[3]) < 0.1
