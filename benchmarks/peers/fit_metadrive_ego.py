"""Fit the MetaDrive ego response model (`srpl_sumo.sim.metadrive_ego`) to MetaDrive 0.4.3's own ego.

MetaDrive (its venv, a subprocess) drives its `DefaultVehicle` with constant and zero-mean random action
sequences (`metadrive_ego_runs.sequences`, 3 s each) from the logged start state of real scenes, without
traffic; the traces (x, y, heading, speed per step) are kept. The model's free constants are then fitted by
least squares on position and speed over every step of every trace, the fit error is printed, and the
constants are written with this command line to `srpl_sumo/sim/metadrive_ego_fit.json`.

Fit scenes: the first `--scenes` driving scenes of ../shared/scenarios_extra/womd_gpudrive (the check,
`compare_metadrive.py response`, uses other scenes and other random sequences).

    python benchmarks/peers/fit_metadrive_ego.py             # MetaDrive traces on 14 scenes, then the fit
    python benchmarks/peers/fit_metadrive_ego.py --reuse      # refit from the traces kept in runs/
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from metadrive_ego_runs import FIT_DATA, FIT_SCENES, ROOT, STEPS, build_folder, displacement, errors_at, run_metadrive, run_model, \
    same_start, scene_files, sequences  # noqa: E402
from srpl_sumo.sim.metadrive_ego import FITTED  # noqa: E402

FIT_SEED = 1000
"""Random sequences of fit scene i come from seed FIT_SEED + i (the check uses other seeds)."""
TRACES = ROOT / "runs" / "metadrive_ego_fit_traces.json"
TEST_TRACES = ROOT / "tests" / "sim" / "data" / "metadrive_ego_traces.json"
TEST_TRACE_NAMES = ("throttle+1.0", "brake-0.5", "left0.1_throttle0.3", "random_iid0.3")


def collect(peer: str, files: list[Path]) -> list[dict]:
    """MetaDrive's traces for every sequence on every fit scene, with each scene's logged start state."""
    with tempfile.TemporaryDirectory(prefix="md_ego_fit_") as tmp:
        folder = Path(tmp) / "scenes"
        scenes = build_folder(files, folder, peer)
        runs = [{"name": name, "seed": i, "actions": a.tolist()}
                for i, _ in enumerate(scenes) for name, a in sequences(FIT_SEED + i).items()]
        traces = run_metadrive(peer, folder, len(scenes), runs)
    by_key = {(r["seed"], r["name"]): r for r in runs}
    out = []
    for t in traces:
        if "error" in t:
            print(f"MetaDrive failed: scene {t['seed']} {t['name']}: {t['error']}", file=sys.stderr)
            continue
        scene = scenes[t["seed"]]
        if not same_start(scene["start"], t["trace"][0]):
            print(f"left out: {scene['file']}: {t['name']}: MetaDrive starts the ego at heading/speed "
                  f"{t['trace'][0][2:]}, the log's first valid step at {scene['start'][2:]}", file=sys.stderr)
            continue
        out.append({**t, "file": Path(scene["file"]).name, "start": scene["start"],
                    "actions": by_key[(t["seed"], t["name"])]["actions"]})
    return out


def simulate_all(params, traces: list[dict]) -> list[np.ndarray]:
    return [run_model(params, t["seed"], t["start"], np.asarray(t["actions"])) for t in traces]


def residuals(values: np.ndarray, base, traces: list[dict]) -> np.ndarray:
    params = dataclasses.replace(base, **dict(zip(FIT_NAMES, map(float, values))))
    out = []
    for t, sim in zip(traces, simulate_all(params, traces)):
        md = np.asarray(t["trace"])
        out += [(displacement(sim)[1:] - displacement(md)[1:]).ravel(), sim[1:, 3] - md[1:, 3]]
    return np.concatenate(out)


FIT_NAMES = FITTED
BOUNDS = ([0.5, 0.3, 0.3, 0.02, 0.2, 0.0, 0.0, 0.0], [1.5, 2.0, 2.0, 1.0, 5.0, 2.0, 0.5, 0.5])


def fit(traces: list[dict]):
    from scipy.optimize import least_squares

    from srpl_sumo.sim.metadrive_ego import MetaDriveEgoParams

    base = MetaDriveEgoParams()
    x0 = np.clip([getattr(base, n) for n in FIT_NAMES], BOUNDS[0], BOUNDS[1]) + 1e-3
    result = least_squares(residuals, x0, bounds=BOUNDS, args=(base, traces), diff_step=1e-3, x_scale="jac",
                           loss="soft_l1", f_scale=0.5, max_nfev=40)  # robust: a few sliding runs must not rule
    return dataclasses.replace(base, **dict(zip(FIT_NAMES, map(float, result.x)))), result


def error_table(params, traces: list[dict], step: int = STEPS) -> dict[str, list[float]]:
    """Per sequence kind: position and speed errors after `step` steps over the traces."""
    by_kind: dict[str, list] = {}
    for t, sim in zip(traces, simulate_all(params, traces)):
        by_kind.setdefault(t["name"], []).append(errors_at(sim, np.asarray(t["trace"]), step))
    return {k: [float(np.median([e[0] for e in v])), float(np.median([e[1] for e in v])),
                float(np.max([e[0] for e in v])), float(np.max([e[1] for e in v])), len(v)]
            for k, v in by_kind.items()}


def print_table(title: str, table: dict) -> None:
    print(title)
    print("| sequence | traces | median pos err m | median speed err m/s | max pos err m | max speed err m/s |")
    print("|---|---|---|---|---|---|")
    for k, (pm, sm, px, sx, n) in table.items():
        print(f"| {k} | {n} | {pm:.3f} | {sm:.3f} | {px:.3f} | {sx:.3f} |")


def git_commit() -> str:
    import subprocess

    proc = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return proc.stdout.strip() or "unknown"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--metadrive-python", default=None, help="the MetaDrive venv's python (else SRPL_METADRIVE_PYTHON "
                                                            "or .peers/metadrive)")
    ap.add_argument("--data", nargs="+", default=[str(FIT_DATA)])
    ap.add_argument("--scenes", type=int, default=FIT_SCENES, help="the first N scene files of --data")
    ap.add_argument("--reuse", action="store_true", help=f"refit from the traces kept at {TRACES}")
    ap.add_argument("--out", default=str(ROOT / "srpl_sumo" / "sim" / "metadrive_ego_fit.json"))
    args = ap.parse_args()
    from srpl_sumo.sim.metadrive_ego import MetaDriveEgoParams
    from srpl_sumo.utils.io import atomic_write_json
    from srpl_sumo.utils.peers import peer_python

    if args.reuse:
        traces = [t for t in json.loads(TRACES.read_text()) if same_start(t["start"], t["trace"][0])]
    else:
        files = scene_files(args.data, "*.json", args.scenes) + scene_files(args.data, "sd_*.pkl", args.scenes)
        traces = collect(str(peer_python("metadrive", args.metadrive_python)), files[:args.scenes])
        atomic_write_json(TRACES, traces)
    if not traces:
        print("no MetaDrive traces to fit")
        return 1
    print_table("before the fit (physical first guesses), after 3 s:", error_table(MetaDriveEgoParams(), traces))
    params, result = fit(traces)
    table = error_table(params, traces)
    print_table("after the fit, after 3 s:", table)
    rms = float(np.sqrt(np.mean(result.fun ** 2)))
    print("constants:", json.dumps({n: round(getattr(params, n), 5) for n in FIT_NAMES}))
    print(f"rms residual over every step (x, y m and speed m/s): {rms:.4f}")
    atomic_write_json(args.out, {
        "command": "python benchmarks/peers/fit_metadrive_ego.py " + shlex.join(sys.argv[1:]), "commit": git_commit(),
        "simulator": "MetaDrive 0.4.3 ScenarioEnv, DefaultVehicle, no traffic",
        "scenes": sorted({t["file"] for t in traces}), "traces": len(traces),
        "constants": {n: round(getattr(params, n), 6) for n in FIT_NAMES},
        "fit_error_after_3s": {k: {"median_position_m": round(v[0], 4), "median_speed_mps": round(v[1], 4)}
                               for k, v in table.items()},
        "rms_residual": round(rms, 5)})
    keep = [t for t in traces if t["name"] in TEST_TRACE_NAMES and t["seed"] in (0, 1)]
    atomic_write_json(TEST_TRACES, {"source": "benchmarks/peers/fit_metadrive_ego.py (MetaDrive 0.4.3 traces)", "traces": keep})
    print(f"wrote {args.out} and {len(keep)} test traces to {TEST_TRACES}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
