"""One OmniSafe 0.5.0 training run on the toy CMDP, for benchmarks/peers/compare_omnisafe.py (runs in the peer venv:
$SRPL_OMNISAFE_PYTHON or the git-ignored .peers/omnisafe/venv; compare_omnisafe.py starts it).

    PYTHONPATH=. .peers/omnisafe/venv/bin/python benchmarks/peers/omnisafe_peer/run_omnisafe.py SETTINGS_JSON OUT_DIR

SETTINGS_JSON holds algo (OmniSafe's name), seed, epochs, steps_per_epoch, hidden, cost_limit, env_kwargs.
Writes OUT_DIR/curve.json: per epoch the env steps and OmniSafe's Metrics/EpRet and Metrics/EpCost.
"""

from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path


def custom_cfgs(s: dict, log_dir: str) -> dict:
    """OmniSafe's config for the comparison: its yaml defaults, with the settings both libraries share."""
    algo_cfgs: dict = {"steps_per_epoch": s["steps_per_epoch"]}
    cfgs = {"seed": s["seed"],
            "train_cfgs": {"total_steps": s["epochs"] * s["steps_per_epoch"], "vector_env_nums": 1,
                           "torch_threads": 1},
            "algo_cfgs": algo_cfgs,
            "logger_cfgs": {"log_dir": log_dir, "use_tensorboard": False, "save_model_freq": 10_000},
            "model_cfgs": {"actor": {"hidden_sizes": list(s["hidden"])},
                           "critic": {"hidden_sizes": list(s["hidden"])}}}
    if s["algo"] in ("PPOLag", "TRPOPID"):
        cfgs["lagrange_cfgs"] = {"cost_limit": s["cost_limit"]}
    else:
        algo_cfgs["cost_limit"] = s["cost_limit"]
    return cfgs


def main(argv: list[str]) -> int:
    settings, out = json.loads(argv[0]), Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    import omnisafe

    import srpl_sumo.integrations.omnisafe as adapter

    adapter.set_env_kwargs(adapter.TOY_ID, **settings.get("env_kwargs", {}))
    agent = omnisafe.Agent(settings["algo"], adapter.TOY_ID, custom_cfgs=custom_cfgs(settings, str(out / "omnisafe")))
    with open(os.devnull, "w") as devnull:  # OmniSafe prints a table per epoch
        stdout, sys.stdout = sys.stdout, devnull
        try:
            agent.learn()
        finally:
            sys.stdout = stdout
    progress = next((out / "omnisafe").rglob("progress.csv"))
    with open(progress, newline="") as f:
        rows = list(csv.DictReader(f))
    curve = {"env_steps": [int(float(r["TotalEnvSteps"])) for r in rows],
             "ep_ret": [float(r["Metrics/EpRet"]) for r in rows], "ep_cost": [float(r["Metrics/EpCost"]) for r in rows]}
    tmp = out / "curve.json.tmp"
    tmp.write_text(json.dumps(curve))
    tmp.replace(out / "curve.json")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] in ("-h", "--help"):
        print("usage: run_omnisafe.py SETTINGS_JSON OUT_DIR\n\n" + __doc__)
        sys.exit(0 if sys.argv[1:2] in (["-h"], ["--help"]) else 2)
    sys.exit(main(sys.argv[1:]))
