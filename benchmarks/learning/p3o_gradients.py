"""Which of P3O's two loss terms steers its update: per minibatch, the reward term's gradient against the penalty's.

    python benchmarks/learning/p3o_first_update.py --form published --cost-limit 1 --epochs 1 \
        --dump-rollout runs/p3o_grad/first_rollout.pt --out runs/p3o_grad/run
    python benchmarks/learning/p3o_gradients.py runs/p3o_grad/first_rollout.pt [--cost-limit 1] [--kappa 20]

P3O's actor loss is L^CLIP_R + kappa * max(0, cost term) (`srpl_sumo/algos/p3o.py`). Where the penalty is on, its
gradient adds to the reward term's; this script measures, on a rollout dumped by `p3o_first_update.py
--dump-rollout` (its initial actor, its batch), over one shuffled pass of 64-sample minibatches: the share of
minibatches whose penalty is on, the median norm of each term's gradient over the actor's parameters there, their
ratio, and the cosine between the two (both are losses to descend: a positive cosine means lowering the cost also
raises the reward surrogate). Both forms, with the cost advantages as the learner gets them (centred, OmniSafe's
buffer) and standardised (the scale the paper's fixed kappa assumes).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import torch

from srpl_sumo.algos import TrainConfig
from srpl_sumo.algos.core.ppo_step import clipped_surrogate_loss
from srpl_sumo.algos.core.trainer import make_learner
from srpl_sumo.algos.p3o import omnisafe_cost_term, published_cost_term


def term_gradients(rollout: dict, form: str, adv_c: torch.Tensor, cost_limit: float, kappa: float,
                   seed: int = 0) -> dict[str, float]:
    """One pass over the rollout at its initial actor: penalty-on share, median gradient norms, ratio, cosine."""
    cfg = TrainConfig.from_dict(json.loads(rollout["train_config"]))
    learner = make_learner(cfg, rollout["obs"].shape[1], rollout["act"].shape[1])
    learner.actor.load_state_dict(rollout["actor"])
    params = list(learner.actor.parameters())
    clip, gamma = cfg.algo_config.clip_ratio, cfg.gamma

    def flat_grad(loss: torch.Tensor) -> torch.Tensor:
        return torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss, params, retain_graph=True)])

    n = rollout["obs"].shape[0]
    order = torch.randperm(n, generator=torch.Generator().manual_seed(seed))
    batches, reward_norms, cost_norms, cosines = 0, [], [], []
    for start in range(0, n - 63, 64):
        idx = order[start:start + 64]
        batches += 1
        dist = learner.actor(rollout["obs"][idx])
        logp = learner.actor.log_prob(dist, rollout["act"][idx])
        reward = clipped_surrogate_loss(logp, rollout["logp"][idx], rollout["adv_r"][idx], clip)
        ratio = torch.exp(logp - rollout["logp"][idx])
        if form == "published":
            cost = published_cost_term(ratio, adv_c[idx], rollout["jc"], cost_limit, clip, gamma)
        else:
            cost = omnisafe_cost_term(ratio, adv_c[idx], rollout["jc"], cost_limit)
        if cost.item() <= 0:
            continue
        g_r, g_c = flat_grad(reward), flat_grad(kappa * cost)
        reward_norms.append(g_r.norm().item())
        cost_norms.append(g_c.norm().item())
        cosines.append(torch.nn.functional.cosine_similarity(g_r, g_c, dim=0).item())
    on = len(cost_norms)
    med = (lambda xs: statistics.median(xs) if xs else float("nan"))
    return {"penalty on": on / max(1, batches), "reward grad": med(reward_norms), "penalty grad": med(cost_norms),
            "ratio": med([c / r for c, r in zip(cost_norms, reward_norms)]), "cosine": med(cosines)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rollout", type=Path, help="a p3o_first_update.py --dump-rollout file")
    p.add_argument("--cost-limit", type=float, default=None, help="d (default: the dumped run's)")
    p.add_argument("--kappa", type=float, default=20.0, help="the penalty weight (default: OmniSafe's 20)")
    args = p.parse_args(argv)
    try:
        rollout = torch.load(args.rollout, map_location="cpu", weights_only=True)
        d = float(rollout["cost_limit"] if args.cost_limit is None else args.cost_limit)
        adv_c = rollout["adv_c"]
    except (OSError, KeyError, RuntimeError) as e:
        print(f"{args.rollout}: not a --dump-rollout file ({type(e).__name__}: {e})", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    print(f"{args.rollout}: {rollout['obs'].shape[0]} samples, Jc {rollout['jc']:.2f}, d {d:g}, kappa {args.kappa:g}, "
          f"std A_r {rollout['adv_r'].std().item():.2f}, std A_c {adv_c.std().item():.2f}")
    print("| form | A_c | penalty on (share of minibatches) | median reward-term grad | median penalty grad | "
          "ratio | cosine |\n|---|---|---|---|---|---|---|")
    for form in ("omnisafe", "published"):
        for name, a in (("centred", adv_c), ("standardised", adv_c / adv_c.std().clamp_min(1e-8))):
            r = term_gradients(rollout, form, a, d, args.kappa)
            print(f"| {form} | {name} | {r['penalty on']:.2f} | {r['reward grad']:.3f} | {r['penalty grad']:.3f} | "
                  f"{r['ratio']:.1f} | {r['cosine']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
