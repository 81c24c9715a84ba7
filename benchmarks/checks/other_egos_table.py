"""`expert_other_egos.py` results by folder: SR, OOR, mean cost, refusals by cause.

    python benchmarks/checks/other_egos_table.py --scenarios ../shared/scenarios ../shared/scenarios_extra \
        --csv runs/other_egos_paper.csv [rerun.csv ...]

Rows of a later CSV replace those of an earlier one with the same `scenario_id` (a rerun of a few scenes).
The folder of `SCENE@TRACK` is the folder of the file whose scenario is SCENE. `--log-cost REPLAY.csv`: as in
`real_scenes_table.py`, the same tasks under replay traffic; adds `cost beyond log`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", nargs="+", required=True)
    ap.add_argument("--csv", nargs="+", required=True)
    ap.add_argument("--log-cost", default=None, metavar="REPLAY_CSV",
                    help="replay-traffic rows of the same tasks and rules: adds `cost beyond log`")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from real_scenes_table import markdown, table

    from srpl_sumo.scenario import ScenarioError, find_scenario_files, load

    folder = {}
    for f in find_scenario_files(args.scenarios):
        try:
            folder[load(f).scenario_id] = f"{Path(f).parent.parent.name}/{Path(f).parent.name}"
        except ScenarioError as e:
            print("refused:", e)
    df = pd.concat([pd.read_csv(c) for c in args.csv], ignore_index=True).drop_duplicates("scenario_id", keep="last")
    names = sorted(set(folder.values()))
    df["scenario_index"] = [names.index(folder.get(str(s).split("@")[0], names[0])) for s in df.scenario_id]
    log_cost = pd.read_csv(args.log_cost) if args.log_cost else None
    print(markdown(table(df.reset_index(drop=True), names, log_cost)))
    bad = df[(df.simulation_error.fillna("").astype(str) == "") & ((~df.success.astype(bool)) | (df.cost > 0))]
    for _, r in bad.iterrows():
        print(f"  not clean: {r.scenario_id}: outcome {r.outcome}, cost {r.cost:g}, RC {r.route_completion:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
