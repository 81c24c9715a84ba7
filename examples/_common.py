"""What the examples share: where the real scenes lie, and one summary line per evaluation."""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENES = ROOT.parent / "shared" / "scenarios" / "womd_gpudrive"
"""The real WOMD scenes beside the project (`../shared/scenarios`, never copied into it)."""


def add_common_args(p: argparse.ArgumentParser, steps: int) -> None:
    """`--steps`, `--scenarios` and the env's task switches, the same in every example."""
    p.add_argument("--steps", type=int, default=steps, help=f"env steps in all (default {steps})")
    p.add_argument("--scenarios", nargs="+", default=[str(DEFAULT_SCENES)],
                   help="scenario files or folders (default ../shared/scenarios/womd_gpudrive)")
    p.add_argument("--traffic", choices=("reactive", "replay"), default="reactive")
    p.add_argument("--rules", choices=("paper", "metadrive", "paper_clamped"), default="metadrive",
                   help="task rules (default metadrive, as `srpl-sumo train`)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache-root", default=str(ROOT / "sumo_nets"), help="conversion cache")


def summary_line(df) -> str:
    """SR / OOR / crash share / mean cost / mean route completion of an `evaluate_policy` frame (a scene that
    could not be started is a row without a length: counted as failed, not as an episode)."""
    failed = int(df["length"].isna().sum())
    df = df[df["length"].notna()]
    return (f"episodes {len(df)}  failed {failed}  SR {df['success'].mean():.3f}  OOR {df['out_of_road'].mean():.3f}  "
            f"crash {(df['crash_steps'] > 0).mean():.3f}  cost {df['cost'].mean():.2f}  "
            f"RC {df['route_completion'].mean():.3f}")
