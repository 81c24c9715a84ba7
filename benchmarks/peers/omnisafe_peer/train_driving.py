"""OmniSafe's own PPOLag (or any OmniSafe on-policy algorithm) trained on the SUMO driving env through the
adapter `srpl_sumo.integrations.omnisafe` (`SRPLSumo-v0`). A check the lead runs by hand in the peer venv
(not in CI, which stays on Python 3.11 without OmniSafe):

    PYTHONPATH=. .peers/omnisafe/venv/bin/python benchmarks/peers/omnisafe_peer/train_driving.py \
        [--algo PPOLag] [--scenarios ../shared/scenarios/womd_scenarionet] [--epochs 2] [--steps-per-epoch 256]

Prints OmniSafe's per-epoch EpRet / EpCost / EpLen and exits non-zero unless every epoch was logged with
finite values and at least one episode finished.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", default="PPOLag", help="an OmniSafe on-policy algorithm (PPOLag, CPO, TRPOPID, ...)")
    p.add_argument("--scenarios", nargs="+", default=[str(ROOT.parent / "shared" / "scenarios" / "womd_scenarionet")])
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--steps-per-epoch", type=int, default=256)
    p.add_argument("--cost-limit", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    import omnisafe

    import srpl_sumo.integrations.omnisafe as adapter

    with tempfile.TemporaryDirectory() as tmp:
        cfgs = {"seed": args.seed,
                "train_cfgs": {"total_steps": args.epochs * args.steps_per_epoch, "vector_env_nums": 1,
                               "torch_threads": 1},
                "algo_cfgs": {"steps_per_epoch": args.steps_per_epoch},
                "logger_cfgs": {"log_dir": str(Path(tmp) / "runs"), "use_tensorboard": False},
                "model_cfgs": {"actor": {"hidden_sizes": [512, 256, 128]}, "critic": {"hidden_sizes": [512, 256, 128]}}}
        if args.algo in ("PPOLag", "TRPOPID", "CPPOPID", "TRPOLag"):
            cfgs["lagrange_cfgs"] = {"cost_limit": args.cost_limit}
        else:
            cfgs["algo_cfgs"]["cost_limit"] = args.cost_limit
        env_kwargs = {"scenarios": args.scenarios, "traffic": "reactive", "cache_root": str(Path(tmp) / "nets")}
        if args.algo == "PPOLag":  # the only yaml that declares env_cfgs
            cfgs["env_cfgs"] = env_kwargs
        else:
            adapter.set_env_kwargs(adapter.SRPL_SUMO_ID, **env_kwargs)
        t0 = time.perf_counter()
        agent = omnisafe.Agent(args.algo, adapter.SRPL_SUMO_ID, custom_cfgs=cfgs)
        ep_ret, ep_cost, ep_len = agent.learn()
        progress = next((Path(tmp) / "runs").rglob("progress.csv"))
        with open(progress, newline="") as f:
            rows = list(csv.DictReader(f))
    print(f"\nOmniSafe {args.algo} on {adapter.SRPL_SUMO_ID} ({', '.join(args.scenarios)}), "
          f"{time.perf_counter() - t0:.0f} s")
    print("| epoch | env steps | EpRet | EpCost | EpLen |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {int(float(r['Train/Epoch'])) + 1} | {int(float(r['TotalEnvSteps']))} | "
              f"{float(r['Metrics/EpRet']):.2f} | {float(r['Metrics/EpCost']):.2f} | {float(r['Metrics/EpLen']):.1f} |")
    ok = len(rows) == args.epochs and all(math.isfinite(v) for v in (ep_ret, ep_cost, ep_len))
    print("PASS" if ok else "FAIL: an epoch is missing or no episode finished")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
