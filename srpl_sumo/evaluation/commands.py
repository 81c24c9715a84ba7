"""`srpl-sumo evaluate`: run a policy over scenarios, one CSV row per episode, a summary on stdout."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("evaluate", help="evaluate expert, random or a checkpoint on scenarios")
    p.add_argument("--policy", required=True, help="expert | random | path to a policy checkpoint (.pt)")
    p.add_argument("--scenarios", required=True, nargs="+", help="scenario files or folders")
    p.add_argument("--traffic", choices=("reactive", "replay"), default="reactive")
    p.add_argument("--rules", choices=("paper", "metadrive"), default="paper",
                   help="task rules: the study's text (default) or MetaDrive 0.4.3 ScenarioEnv's (DESIGN.md)")
    p.add_argument("--episodes", type=int, default=None, help="default: each scenario once")
    p.add_argument("--noise", type=float, default=0.0, help="Gaussian lidar noise sigma")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache-root", default="sumo_nets")
    p.add_argument("--out", required=True, help="CSV file, one row per episode")
    p.set_defaults(func=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
    import sys

    from ..utils.io import atomic_write, atomic_write_json
    from ..utils.provenance import versions
    from .episodes import evaluate_policy

    policy: object = args.policy
    if args.policy not in ("expert", "random"):
        path = Path(args.policy)
        if not path.is_file():
            print(f"{path}: --policy: no such checkpoint (or use expert / random)", file=sys.stderr)
            return 2
        from ..algos import load_policy  # lazy: torch only when a checkpoint is evaluated

        try:
            policy = load_policy(path)
        except (OSError, ValueError, KeyError, RuntimeError) as e:
            print(f"{path}: --policy: cannot load checkpoint: {e}", file=sys.stderr)
            return 2
    for s in args.scenarios:
        if not Path(s).exists():
            print(f"{s}: --scenarios: no such file or folder", file=sys.stderr)
            return 2
    from ..env.config import DrivingConfig

    df = evaluate_policy(policy, args.scenarios, traffic=args.traffic, episodes=args.episodes,
                         noise_sigma=args.noise, seed=args.seed, cache_root=args.cache_root,
                         config=DrivingConfig(rules=args.rules))
    out = Path(args.out)
    atomic_write(out, lambda p: df.to_csv(p, index=False))
    atomic_write_json(out.with_suffix(out.suffix + ".meta.json"), {
        "command": "evaluate", "policy": str(args.policy), "scenarios": [str(s) for s in args.scenarios],
        "traffic": args.traffic, "rules": args.rules, "episodes": args.episodes, "noise_sigma": args.noise, "seed": args.seed,
        "versions": versions()})
    failed = df["simulation_error"].fillna("").astype(str).str.len() > 0
    print(summary_table(df[~failed]))
    if failed.any():
        print(f"{int(failed.sum())} episode(s) failed:", file=sys.stderr)
        for msg in df.loc[failed, "simulation_error"].astype(str).head(10):
            print(f"  {msg}", file=sys.stderr)
    print(f"wrote {out} ({len(df)} episodes)")
    return 0


def summary_table(df) -> str:
    """Mean (std) of Reward, Cost, RC, SR, OOR over the episodes, as a small Markdown table."""
    cols = [("Reward", "reward"), ("Cost", "cost"), ("RC", "route_completion"), ("SR", "success"),
            ("OOR", "out_of_road")]
    lines = ["| metric | mean (std) |", "|---|---|"]
    for name, c in cols:
        v = df[c].astype(float) if len(df) else df[c]
        lines.append(f"| {name} | {v.mean():.2f} ({v.std(ddof=0):.2f}) |")
    lines.append(f"| episodes | {len(df)} |")
    return "\n".join(lines)
