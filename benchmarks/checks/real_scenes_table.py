"""Expert results by folder from `srpl-sumo evaluate` CSVs: SR, OOR, mean cost, refusals (by cause).

    python benchmarks/checks/real_scenes_table.py --scenarios ../shared/scenarios ../shared/scenarios_extra \
        --csv runs/after/expert_paper_reactive.csv [more.csv ...]

Each CSV must come from `evaluate --scenarios` with the same folders in the same order (one row per scenario,
`scenario_index` in the order `find_scenario_files` lists them). Refused rows (`simulation_error`) are counted
by cause and left out of the means.

`--log-cost REPLAY.csv`: the same Expert tasks under replay traffic and the same rules. There every box is
where the log has it, so its cost is the log's own contacts (two logged boxes that touch); the table then
adds `cost beyond log`: the mean over episodes of max(cost - that task's replay cost, 0), what the
simulation (reactive traffic) adds. Rows are paired by `scenario_id`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd


def folder_of(scenarios: list[str]) -> list[str]:
    from srpl_sumo.scenario import find_scenario_files

    out = []
    for f in find_scenario_files(scenarios):
        out.append(f"{Path(f).parent.parent.name}/{Path(f).parent.name}")
    return out


def table(df: pd.DataFrame, folders: list[str], log_cost: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per folder and overall; `log_cost`: replay-traffic rows of the same tasks (module docstring)."""
    from srpl_sumo.evaluation.episodes import failure_cause

    df = df.copy()
    if log_cost is not None:
        base = log_cost.drop_duplicates("scenario_id", keep="last").set_index("scenario_id").cost.astype(float)
        df["beyond"] = (df.cost.astype(float) - df.scenario_id.map(base).fillna(0.0)).clip(lower=0.0)
    df["folder"] = [folders[i] if i < len(folders) else "?" for i in df.scenario_index.astype(int)]
    bad = df.simulation_error.fillna("").astype(str) != ""
    rows = []
    for name, g in list(df.groupby("folder")) + [("all", df)]:
        ok = g[~bad.loc[g.index]]
        causes = g.loc[bad.loc[g.index], "simulation_error"].map(failure_cause).value_counts()
        rows.append({"folder": name, "episodes": len(ok), "SR": ok.success.astype(float).mean(),
                     "OOR": ok.out_of_road.astype(float).mean(), "cost": ok.cost.astype(float).mean(),
                     **({"cost beyond log": ok.beyond.mean()} if log_cost is not None else {}),
                     "refused": int(bad.loc[g.index].sum()),
                     "refusal causes": "; ".join(f"{n}x {c}" for c, n in causes.items())})
    return pd.DataFrame(rows)


def markdown(t: pd.DataFrame) -> str:
    cells = [[f"{v:.3f}" if isinstance(v, float) else str(v) for v in row] for row in t.itertuples(index=False)]
    lines = ["| " + " | ".join(t.columns) + " |", "|" + "---|" * len(t.columns)]
    return "\n".join(lines + ["| " + " | ".join(c) + " |" for c in cells])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", required=True)
    ap.add_argument("--csv", nargs="+", required=True)
    ap.add_argument("--log-cost", default=None, metavar="REPLAY_CSV",
                    help="replay-traffic rows of the same tasks and rules: adds `cost beyond log`")
    args = ap.parse_args()
    folders = folder_of(args.scenarios)
    log_cost = pd.read_csv(args.log_cost) if args.log_cost else None
    for f in args.csv:
        df = pd.read_csv(f)
        print(f"\n{f} (rules={df.rules.iloc[0]}, traffic={df.traffic.iloc[0]})\n")
        print(markdown(table(df, folders, log_cost)))
        bad = df[(df.simulation_error.fillna("") == "") & ((~df.success.astype(bool)) | (df.cost > 0))]
        for _, r in bad.iterrows():
            print(f"  not clean: {r.scenario_id}: outcome {r.outcome}, cost {r.cost:g}, RC {r.route_completion:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
