"""OmniSafe's PPOLag trained on the driving env through `srpl_sumo.integrations.omnisafe` (`SRPLSumo-v0`).

OmniSafe 0.5.0 needs Python 3.10 and its own venv (`bash benchmarks/peers/omnisafe_peer/setup.sh` builds it at
`.peers/omnisafe/venv`, or give its Python by SRPL_OMNISAFE_PYTHON); run this script with that Python:

    PYTHONPATH=. .peers/omnisafe/venv/bin/python examples/omnisafe_ppo_lag.py --steps 2048 \
        --scenarios ../shared/scenarios/womd_gpudrive

Importing the adapter registers the CMDP; `env_cfgs` are the env's own keyword arguments (PPOLag's yaml is
the one that accepts them). One env per CMDP (`vector_env_nums` 1: libsumo runs one SUMO per process).
OmniSafe's cost is the env's per-step `info["cost"]`. Prints OmniSafe's per-epoch metrics, e.g.:

    epoch 1  steps 1024  EpRet 1.93  EpCost 2.00  EpLen 23.4
    epoch 2  steps 2048  EpRet 2.41  EpCost 1.83  EpLen 26.0
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

from _common import add_common_args


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_args(p, steps=2048)
    p.add_argument("--steps-per-epoch", type=int, default=1024)
    p.add_argument("--cost-limit", type=float, default=3.0)
    p.add_argument("--out", type=Path, default=None, help="OmniSafe's log dir (default: a temporary one)")
    args = p.parse_args()

    import omnisafe

    import srpl_sumo.integrations.omnisafe as adapter  # registers SRPLSumo-v0

    with tempfile.TemporaryDirectory() as tmp:
        log_dir = args.out or Path(tmp)
        cfgs = {"seed": args.seed,
                "train_cfgs": {"total_steps": args.steps, "vector_env_nums": 1, "torch_threads": 1},
                "algo_cfgs": {"steps_per_epoch": args.steps_per_epoch},
                "lagrange_cfgs": {"cost_limit": args.cost_limit},
                "logger_cfgs": {"log_dir": str(log_dir), "use_tensorboard": False},
                "env_cfgs": {"scenarios": args.scenarios, "traffic": args.traffic, "rules": args.rules,
                             "cache_root": args.cache_root}}
        agent = omnisafe.Agent("PPOLag", adapter.SRPL_SUMO_ID, custom_cfgs=cfgs)
        agent.learn()
        with open(next(Path(log_dir).rglob("progress.csv")), newline="") as f:
            for r in csv.DictReader(f):
                print(f"epoch {int(float(r['Train/Epoch'])) + 1}  steps {int(float(r['TotalEnvSteps']))}  "
                      f"EpRet {float(r['Metrics/EpRet']):.2f}  EpCost {float(r['Metrics/EpCost']):.2f}  "
                      f"EpLen {float(r['Metrics/EpLen']):.1f}", flush=True)


if __name__ == "__main__":
    main()
