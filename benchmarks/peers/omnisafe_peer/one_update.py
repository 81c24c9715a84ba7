"""One update, two libraries: the same initial weights and the same batch through OmniSafe 0.5.0's update and
srpl-sumo's, then every parameter compared. Runs in the OmniSafe peer venv (it imports both libraries):

    PYTHONPATH=. .peers/omnisafe/venv/bin/python benchmarks/peers/omnisafe_peer/one_update.py [--out result.json]

A full-batch minibatch and one pass make the update independent of either library's shuffling. Jc is put
into OmniSafe's Metrics/EpCost window and passed to ours. CPO runs with Jc below and above the limit, once
with direction="omnisafe" (must match) and once with "exact" (differs where the sign of r matters).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import torch

N, OBS_DIM, ACT_DIM, HIDDEN, COST_LIMIT = 256, 3, 2, [16, 16], 2.5
TOLERANCE = 1e-5

CASES = [  # (our name, OmniSafe name, Jc, CPO direction)
    ("ppo_lag", "PPOLag", 4.0, None), ("p3o", "P3O", 3.0, None), ("trpo_pid", "TRPOPID", 4.0, None),
    ("crpo", "OnCRPO", 1.0, None), ("crpo", "OnCRPO", 6.0, None),
    *[("cpo", "CPO", jc, d) for d in ("omnisafe", "exact") for jc in (1.0, 2.499, 2.501, 4.0)],
]
"""CPO's Jc values give cases 3 (safe), 2 (safe, the step would violate), 1 (violated, recoverable) and 0."""


def _omnisafe_algo(label: str, log_dir: str):
    import omnisafe

    import srpl_sumo.integrations.omnisafe as adapter

    algo_cfgs = {"steps_per_epoch": N, "batch_size": N, "update_iters": 1}
    cfgs = {"seed": 0, "train_cfgs": {"total_steps": N, "vector_env_nums": 1, "torch_threads": 1},
            "algo_cfgs": algo_cfgs, "logger_cfgs": {"log_dir": log_dir, "use_tensorboard": False},
            "model_cfgs": {"actor": {"hidden_sizes": HIDDEN}, "critic": {"hidden_sizes": HIDDEN}}}
    if label in ("PPOLag", "TRPOPID"):
        cfgs["lagrange_cfgs"] = {"cost_limit": COST_LIMIT}
    else:
        algo_cfgs["cost_limit"] = COST_LIMIT
    return omnisafe.Agent(label, adapter.TOY_ID, custom_cfgs=cfgs).agent


def _batch(actor) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(7)
    obs = torch.randn(N, OBS_DIM, generator=g)
    with torch.no_grad():
        dist = actor(obs)
        act = dist.mean + dist.stddev * torch.randn(N, ACT_DIM, generator=g)
        logp = dist.log_prob(act).sum(-1)
    adv_r = torch.randn(N, generator=g) + 0.5 * obs[:, 0]
    adv_r = (adv_r - adv_r.mean()) / (adv_r.std(unbiased=False) + 1e-8)
    adv_c = torch.randn(N, generator=g).abs() + 0.5 * obs[:, 0]
    adv_c = adv_c - adv_c.mean()
    return {"obs": obs, "act": act, "logp": logp, "adv_r": adv_r, "adv_c": adv_c,
            "target_value_r": torch.randn(N, generator=g), "target_value_c": torch.randn(N, generator=g).abs()}


def one_case(name: str, label: str, jc: float, direction: str | None) -> dict:
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.buffer import RolloutBatch
    from srpl_sumo.algos.core.trainer import make_learner

    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as log_dir:
        omni = _omnisafe_algo(label, log_dir)
        ac = omni._actor_critic
        algo_config = {"minibatch_size": N, "update_iters": 1}
        if direction is not None:
            algo_config["direction"] = direction
        ours = make_learner(TrainConfig(algo=name, hidden_sizes=tuple(HIDDEN), cost_limit=COST_LIMIT,
                                        algo_config=algo_config), OBS_DIM, ACT_DIM)
        ours.actor.mean.load_state_dict(ac.actor.mean.state_dict())
        ours.actor.log_std.data.copy_(ac.actor.log_std.data)
        ours.reward_critic.net.load_state_dict(ac.reward_critic.critic_0.state_dict())
        ours.cost_critic.net.load_state_dict(ac.cost_critic.critic_0.state_dict())
        data = _batch(ac.actor)
        batch = RolloutBatch(obs=data["obs"], act=data["act"], logp=data["logp"], adv_r=data["adv_r"],
                             adv_c=data["adv_c"], target_r=data["target_value_r"], target_c=data["target_value_c"])
        initial = [q.detach().clone() for q in ours.actor.parameters()]
        info = ours.update(batch, jc)
        omni._logger._data["Metrics/EpCost"].append(jc)
        omni._buf.get = lambda: {k: v.clone() for k, v in data.items()}
        omni._update()
        pairs = [(ours.actor.mean, ac.actor.mean), (ours.reward_critic.net, ac.reward_critic.critic_0),
                 (ours.cost_critic.net, ac.cost_critic.critic_0)]
        diffs = [float((a - b).abs().max()) for x, y in pairs for a, b in zip(x.parameters(), y.parameters())]
        diffs.append(float((ours.actor.log_std - ac.actor.log_std).abs().max()))
        moved = float(max((a - b).abs().max() for a, b in zip(ours.actor.parameters(), initial)))
    out = {"algo": name, "omnisafe": label, "jc": jc, "direction": direction, "max_abs_diff": max(diffs),
           "actor_moved": moved, "cpo_case": info.get("charts/cpo_case")}
    out["match"] = out["max_abs_diff"] <= TOLERANCE
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    args = p.parse_args(argv)
    rows = []
    for case in CASES:
        rows.append(one_case(*case))
        r = rows[-1]
        print(f"{r['omnisafe']:8s} Jc={r['jc']:.3f} {r['direction'] or '':9s} case={r['cpo_case']} "
              f"max|diff|={r['max_abs_diff']:.2e} actor moved {r['actor_moved']:.2e} "
              f"{'MATCH' if r['match'] else 'DIFFER'}", flush=True)
    if args.out is not None:
        args.out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
