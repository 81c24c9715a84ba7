"""How far P3O's first updates move the policy, with its penalty active or not, from a finished run's own config.

    python benchmarks/learning/p3o_first_update.py --kappa 20 --cost-limit 3 --out runs/p3o_kl/kappa20

Reads the training run's `config.json` (default: real_2core's P3O seed 0; every setting, scenario list and seed
as it ran), changes only kappa, the cost limit and the length (two epochs), trains, then prints each epoch's KL,
passes, actor loss and episode cost. The first epoch's rollout is the run's own (same seed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import pandas as pd

from srpl_sumo.algos import TrainConfig, train

RUN = Path("reports/real_2core/cells/train-womd-p3o-base-s0/run")
COLUMNS = ["env_steps", "charts/kl", "charts/update_passes", "losses/actor", "costs/episode_cost", "costs/jc"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kappa", type=float, default=20.0, help="P3O's penalty weight (default: OmniSafe's 20)")
    p.add_argument("--cost-limit", type=float, default=3.0, help="d (default: the driving limit, 3)")
    p.add_argument("--run", type=Path, default=RUN, help=f"a P3O training run directory (default: {RUN})")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    path = args.run / "config.json"
    try:
        cfg = TrainConfig.from_dict(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError) as e:
        print(f"{path}: {e} (run `run_matrix.py --preset real_2core` first)", file=sys.stderr)
        return 2
    if cfg.algo != "p3o":
        print(f"{path}: algo: {cfg.algo!r}, not a P3O run", file=sys.stderr)
        return 2
    cfg = dataclasses.replace(cfg, total_steps=2 * cfg.steps_per_epoch, cost_limit=args.cost_limit,
                              algo_config=dataclasses.replace(cfg.algo_config, kappa=args.kappa))
    run = Path(train(cfg, args.out, progress=False))
    print(pd.read_csv(run / "progress.csv")[COLUMNS].round(4).to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
