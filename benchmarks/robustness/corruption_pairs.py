"""Two groups of policies under every corruption, scene by scene: trained clean against trained under corruptions.

    python benchmarks/robustness/corruption_pairs.py --out runs/corruptions/dr \
        --a syn100-clean-s0 syn100-clean-s1 --b syn100-corrupted-s0 syn100-corrupted-s1

Reads the episode CSVs that `corruption_table.py` wrote under OUT/episodes (`STEM__CORRUPTION-SEVERITY.csv`). Per
corruption, each scene's value is its mean over the five severities and the group's seeds (a scene's severities are
not independent draws, so they are not pairs of their own; the same rule as the SRPL-vs-baseline test of
docs/corruptions.md); the pairs are the scenes, compared with the paired Wilcoxon signed-rank test
(`evaluation.stats.paired_wilcoxon`). Prints and writes OUT/pairs.md / .csv: SR and cost of both groups, the
difference B - A, p and the effect size r, per corruption and over all corruptions (`all`: each scene's mean over
every corruption and severity).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from srpl_sumo.evaluation.stats import paired_wilcoxon
from srpl_sumo.report.tables import render_frame_markdown
from srpl_sumo.utils.io import atomic_write_text


def episodes(folder: Path, stems: list[str]) -> pd.DataFrame:
    """Every episode of `stems`, with its stem, corruption and severity."""
    frames = []
    for stem in stems:
        files = sorted(folder.glob(f"{stem}__*.csv"))
        if not files:
            raise FileNotFoundError(f"{folder}: no episodes of {stem} ({stem}__CORRUPTION-SEVERITY.csv)")
        for f in files:
            name, _, sev = f.stem.split("__", 1)[1].rpartition("-")
            df = pd.read_csv(f, usecols=["scenario_id", "success", "cost", "out_of_road"])
            frames.append(df.assign(stem=stem, corruption=name, severity=int(sev)))
    return pd.concat(frames, ignore_index=True)


def scene_means(df: pd.DataFrame, corruption: str) -> pd.DataFrame:
    """Per scene, the mean over severities and seeds of one corruption (`all`: every one but clean)."""
    rows = df["corruption"] != "clean" if corruption == "all" else df["corruption"] == corruption
    return df[rows].groupby("scenario_id")[["success", "cost", "out_of_road"]].mean()


def pair_table(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
    rows = []
    corruptions = ["clean"] + sorted(set(a["corruption"]) - {"clean"}) + ["all"]
    for name in corruptions:
        sa, sb = (scene_means(df, name) for df in (a, b))
        scenes = sa.index.intersection(sb.index)
        row: dict = {"corruption": name, "scenes": len(scenes)}
        for metric, label in (("success", "SR"), ("cost", "Cost"), ("out_of_road", "OOR")):
            x, y = sa.loc[scenes, metric].to_numpy(float), sb.loc[scenes, metric].to_numpy(float)
            row[f"A {label}"], row[f"B {label}"], row[f"B - A {label}"] = x.mean(), y.mean(), (y - x).mean()
            if label != "OOR":
                w = paired_wilcoxon(x, y)
                row[f"p {label}"], row[f"r {label}"] = w.p_value, w.r
        rows.append(row)
    return pd.DataFrame(rows).set_index("corruption")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="a corruption_table.py --out")
    p.add_argument("--a", nargs="+", required=True, metavar="STEM", help="group A's policy stems (e.g. trained clean)")
    p.add_argument("--b", nargs="+", required=True, metavar="STEM", help="group B's (e.g. trained under corruptions)")
    args = p.parse_args(argv)
    try:
        a, b = episodes(args.out / "episodes", args.a), episodes(args.out / "episodes", args.b)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    table = pair_table(a, b)
    head = (f"A: {', '.join(args.a)}; B: {', '.join(args.b)}; per scene the mean over severities and seeds; "
            f"p, r: paired Wilcoxon over the scenes\n\n")
    text = head + render_frame_markdown(table.replace({np.nan: None}), ".3f") + "\n"
    atomic_write_text(args.out / "pairs.md", text)
    atomic_write_text(args.out / "pairs.csv", table.to_csv())
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
