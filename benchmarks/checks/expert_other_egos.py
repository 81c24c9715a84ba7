"""Fidelity check beyond the named egos: the Expert (log replay) with other logged vehicles as the ego.

    python benchmarks/checks/expert_other_egos.py [--per-scene 4] [--task paper] [--traffic reactive] [--rules metadrive]
        [--cache-root sumo_nets] [--out rows.csv] [PATH ...]

Each real scene also holds drives of other vehicles (`Scenario.ego_candidates`, moving and fully
valid); their logged drives must succeed without cost as the SDC's do. Per scene the `--per-scene`
longest drives over 10 m are replayed. Prints SR / OOR / mean cost per dataset and every episode with
cost or failure (the ones to look at with `srpl-sumo view` and the env's info).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "scenarios"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--per-scene", type=int, default=4)
    ap.add_argument("--task", choices=("paper", "metadrive"), default="paper",
                    help="task profile (env.config.task_config); metadrive: MetaDrive's footprint, observation, replay")
    ap.add_argument("--traffic", choices=("reactive", "replay"), default=None,
                    help="default: the task's (reactive for paper, replay for metadrive)")
    ap.add_argument("--rules", choices=("paper", "metadrive"), default="metadrive")
    ap.add_argument("--out", default=None, help="also stream one CSV row per episode here")
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    ap.add_argument("paths", nargs="*", default=[str(SHARED)])
    args = ap.parse_args()
    from srpl_sumo.env.config import TASK_TRAFFIC, task_config
    from srpl_sumo.evaluation.episodes import evaluate_policy
    from srpl_sumo.scenario import ScenarioError, find_scenario_files, load

    scenes = []
    for f in find_scenario_files(args.paths):
        try:
            scenes += load(f).other_ego_drives(args.per_scene)
        except ScenarioError as e:  # a refused file is listed, the rest go on
            print("refused:", e)
    args.traffic = args.traffic or TASK_TRAFFIC[args.task]
    t0 = time.time()  # refused episodes (screened out: no driving task) are listed, not averaged
    df = evaluate_policy("expert", scenes, traffic=args.traffic, cache_root=args.cache_root, progress=True,
                         config=task_config(args.task, rules=args.rules), rows_csv=args.out)
    df["dataset"] = [scenes[i].dataset for i in df.scenario_index]
    print(f"{len(df)} episodes (task={args.task}, {args.traffic} traffic, rules={args.rules}) in {time.time() - t0:.0f} s")
    refused = df[df.simulation_error.fillna("").astype(str) != ""]
    for reason in refused.simulation_error:
        print("refused:", reason)
    df = df.drop(refused.index)
    table = df.groupby("dataset")[["success", "out_of_road", "cost"]].mean()
    table.loc["all"] = df[["success", "out_of_road", "cost"]].mean()
    print(table.round(3).to_string())
    bad = df[(~df.success.astype(bool)) | (df.cost > 0)]
    cols = ["dataset", "scenario_id", "success", "out_of_road", "cost", "crash_steps", "route_completion", "length"]
    print(bad[cols].to_string() if len(bad) else "no episode with cost or failure")
    return 0


if __name__ == "__main__":
    sys.exit(main())
