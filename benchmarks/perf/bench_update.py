"""Per-step costs of the learner, apart from the env: the update's minibatch and the rollout policy.

    python benchmarks/perf/bench_update.py [--repeats 5] [--threads 1]

Rows, each against a baseline measured in the same run (median of repeats, CPU, hidden [512, 256, 128],
observation 156):
- one Adam step on a critic, torch's fused kernel (`core.networks.adam`) vs the reference loop;
- one PPO minibatch of 64 (reward-critic, cost-critic and actor steps), fused vs reference Adam;
- one critic step on a minibatch of 64 as the learner takes it (the critic_norm penalty's gradient added by
  hand) vs OmniSafe's formulation (the penalty backpropagated through autograd);
- the learner's work per env step inside `collect_segment` on an env that costs nothing, against the
  three frozen numpy networks evaluated per step (what acting plus per-step critics would cost) and the
  actor alone (what acting needs);
- a whole PPOLag update (`--update-samples` samples, a fixed number of passes) with the critics' steps on
  their own threads beside the actor's (update_threads 2, single-threaded ops) against the sequential update
  on one thread and on two intra-op threads; the threaded one must give the same weights as one thread;
- the same minibatch's bare GEMMs (the products `minibatch_gflop` counts, as `torch.mm` on plain tensors: no
  autograd, activations, loss or optimiser) against the whole fused minibatch: the floor for batches of 64;
- the roofline: the floating-point work of one PPO minibatch (forward and backward of the three networks,
  counted from the layer shapes) over its measured time, against the best rate torch's GEMM reaches on this
  machine (a 1024^3 product, all cores), and the lower bound that rate puts on an epoch's update.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import time

import gymnasium as gym
import numpy as np
import torch

from timing import median_per_call_s

OBS_DIM, ACT_DIM, HIDDEN, MINIBATCH = 156, 2, (512, 256, 128), 64


class FreeEnv(gym.Env):
    """Constant observations, 100-step episodes, zero cost: only the learner's side of a step is left."""

    observation_space = gym.spaces.Box(0.0, 1.0, (OBS_DIM,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.full(OBS_DIM, 0.5, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.full(OBS_DIM, 0.5, np.float32), 0.0, False, self.t >= 100, {"cost": 0.0}


def _median_ms(fn, calls: int, repeats: int) -> float:
    return 1e3 * median_per_call_s(fn, calls, repeats)


def adam_step_ms(fused: bool, repeats: int) -> float:
    from srpl_sumo.algos.core.networks import adam, mlp

    net = mlp(OBS_DIM, HIDDEN, 1)
    opt = adam(net.parameters(), 3e-4) if fused else torch.optim.Adam(net.parameters(), lr=3e-4)
    for p in net.parameters():
        p.grad = torch.randn_like(p)
    return _median_ms(opt.step, 200, repeats)


def minibatch_ms(fused: bool, repeats: int) -> float:
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.trainer import make_learner

    torch.manual_seed(0)
    learner = make_learner(TrainConfig(algo="ppo_lag"), OBS_DIM, ACT_DIM)
    if not fused:
        learner.actor_optimizer = torch.optim.Adam(learner.actor.parameters(), lr=3e-4)
        learner.reward_critic_optimizer = torch.optim.Adam(learner.reward_critic.parameters(), lr=3e-4)
        learner.cost_critic_optimizer = torch.optim.Adam(learner.cost_critic.parameters(), lr=3e-4)
    g = torch.Generator().manual_seed(0)
    obs, act = torch.rand(MINIBATCH, OBS_DIM, generator=g), torch.randn(MINIBATCH, ACT_DIM, generator=g)
    target, adv = torch.randn(MINIBATCH, generator=g), torch.randn(MINIBATCH, generator=g)
    logp_old = learner.actor.log_prob(learner.actor(obs), act).detach()

    def step() -> None:  # the body of one PPO minibatch (algos/ppo.py)
        learner.critic_step(obs, target, target)
        learner.actor_optimizer.zero_grad()
        logp = learner.actor.log_prob(learner.actor(obs), act)
        loss = -(torch.exp(logp - logp_old) * adv).mean()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(learner.actor.parameters(), learner.max_grad_norm)
        learner.actor_optimizer.step()

    return _median_ms(step, 40, repeats)


def critic_step_ms(direct: bool, repeats: int) -> float:
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.trainer import make_learner

    torch.manual_seed(0)
    learner = make_learner(TrainConfig(algo="ppo_lag"), OBS_DIM, ACT_DIM)
    critic, opt, coef = learner.reward_critic, learner.reward_critic_optimizer, learner.critic_norm_coef
    g = torch.Generator().manual_seed(0)
    obs, target = torch.rand(MINIBATCH, OBS_DIM, generator=g), torch.randn(MINIBATCH, generator=g)

    def autograd_penalty() -> None:  # OmniSafe: loss += coef * sum(theta^2), then backward
        opt.zero_grad()
        loss = torch.nn.functional.mse_loss(critic(obs), target)
        loss = loss + coef * sum(p.pow(2).sum() for p in critic.parameters())
        loss.backward()
        torch.nn.utils.clip_grad_norm_(critic.parameters(), learner.max_grad_norm)
        opt.step()
        float(loss.detach())

    fn = (lambda: learner._critic_step(critic, opt, obs, target)) if direct else autograd_penalty
    return _median_ms(fn, 100, repeats)


def minibatch_gflop(batch: int = MINIBATCH) -> float:
    """FLOPs of one PPO minibatch from the layer shapes: per Linear, 2*B*in*out forward, as much again for
    the weight gradient and for the input gradient (none for the first layer: the observation needs none),
    three networks (actor, two critics). Elementwise work and Adam are left out: a lower bound."""
    sizes = (OBS_DIM,) + HIDDEN
    flops = 0.0
    for net_out in (ACT_DIM, 1, 1):
        dims = sizes + (net_out,)
        for k, (i, o) in enumerate(itertools.pairwise(dims)):
            flops += 2 * batch * i * o * (2 if k == 0 else 3)
    return flops / 1e9


def bare_gemms_ms(repeats: int, batch: int = MINIBATCH) -> float:
    """Milliseconds of the products `minibatch_gflop` counts, alone: per network and Linear, the forward
    product, the weight-gradient product and (past the first layer) the input-gradient product."""
    g = torch.Generator().manual_seed(0)
    sizes = (OBS_DIM,) + HIDDEN
    nets = [[torch.rand(i, o, generator=g) for i, o in itertools.pairwise(sizes + (out,))] for out in (ACT_DIM, 1, 1)]
    x = torch.rand(batch, OBS_DIM, generator=g)

    def products() -> None:
        for weights in nets:
            acts = [x]
            for w in weights:
                acts.append(acts[-1] @ w)
            grad = torch.ones_like(acts[-1])
            for k in range(len(weights) - 1, -1, -1):
                acts[k].t() @ grad
                if k > 0:
                    grad = grad @ weights[k].t()

    return _median_ms(products, 40, repeats)


def gemm_peak_gflops(repeats: int) -> float:
    """GFLOP/s of a 1024 x 1024 x 1024 float32 product on torch's current thread count (the best case)."""
    a, b = torch.rand(1024, 1024), torch.rand(1024, 1024)
    ms = _median_ms(lambda: a @ b, 10, repeats)
    return 2 * 1024 ** 3 / (ms / 1e3) / 1e9


def rollout_us(repeats: int) -> dict[str, float]:
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.normalize import RunningNormalizer
    from srpl_sumo.algos.core.rollout import RolloutPolicy, SegmentJob, collect_segment
    from srpl_sumo.algos.core.trainer import make_learner

    torch.manual_seed(0)
    policy = RolloutPolicy(make_learner(TrainConfig(algo="ppo_lag"), OBS_DIM, ACT_DIM), RunningNormalizer(OBS_DIM))
    steps = 1000
    job = SegmentJob(policy, 0, np.zeros((steps, ACT_DIM), np.float32), np.full(ACT_DIM, -1, np.float32),
                     np.ones(ACT_DIM, np.float32), "free")
    env = FreeEnv()
    x = np.full((1, OBS_DIM), 0.5, np.float32)
    return {"segment": 1e3 * _median_ms(lambda: collect_segment(env, job), 1, repeats) / steps,
            "three_nets": 1e3 * _median_ms(lambda: (policy.mean(x), policy.values(x)), 500, repeats),
            "actor": 1e3 * _median_ms(lambda: policy.mean(x), 500, repeats)}


def whole_update_s(args) -> dict:
    """Median seconds of one PPOLag update per variant, each from the same initial weights and batch."""
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.buffer import random_batch
    from srpl_sumo.algos.core.trainer import make_learner

    n = args.update_samples
    batch = random_batch(n, OBS_DIM, ACT_DIM)
    cfg = TrainConfig(algo="ppo_lag", algo_config={"target_kl": 1e9, "update_iters": args.update_passes})
    variants = {"sequential, 1 thread": (1, 1), "threaded, update_threads 2": (1, 2),
                "sequential, 2 intra-op threads": (2, 1)}
    times: dict = {name: [] for name in variants}
    weights = {}
    for _ in range(args.repeats):
        for name, (intra, threads) in variants.items():  # alternate: a change in load hits all alike
            torch.manual_seed(0)
            learner = make_learner(cfg, OBS_DIM, ACT_DIM)
            learner.update_threads = threads
            torch.set_num_threads(intra)
            t0 = time.perf_counter()
            learner.update(batch, jc=2.0)
            times[name].append(time.perf_counter() - t0)
            weights[name] = [p.detach().clone() for p in learner.reward_critic.parameters()] + \
                [p.detach().clone() for p in learner.actor.parameters()]
    torch.set_num_threads(args.threads)
    out = {name: statistics.median(ts) for name, ts in times.items()}
    out["identical"] = all(torch.equal(a, b) for a, b in zip(weights["sequential, 1 thread"],
                                                               weights["threaded, update_threads 2"]))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=1, help="torch threads (training's default is 1)")
    p.add_argument("--update-samples", type=int, default=4096, help="samples of the whole-update rows")
    p.add_argument("--update-passes", type=int, default=2, help="passes over them (KL early stop off)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"## learner costs (CPU, torch threads {args.threads}, median of {args.repeats})")
    print("| what | measured | baseline | baseline is | ratio |")
    print("|---|---|---|---|---|")
    fused, ref = adam_step_ms(True, args.repeats), adam_step_ms(False, args.repeats)
    print(f"| Adam step, [512, 256, 128] critic, fused | {fused:.3f} ms | {ref:.3f} ms | reference loop "
          f"| {fused / ref:.2f} |")
    fused, ref = minibatch_ms(True, args.repeats), minibatch_ms(False, args.repeats)
    print(f"| PPO minibatch of {MINIBATCH}, three networks, fused Adam | {fused:.2f} ms | {ref:.2f} ms "
          f"| reference Adam | {fused / ref:.2f} |")
    direct, autograd = critic_step_ms(True, args.repeats), critic_step_ms(False, args.repeats)
    print(f"| critic step, minibatch of {MINIBATCH}, penalty gradient added directly | {direct:.2f} ms "
          f"| {autograd:.2f} ms | penalty through autograd (OmniSafe) | {direct / autograd:.2f} |")
    r = rollout_us(args.repeats)
    print(f"| collect_segment, learner's work per env step | {r['segment']:.0f} us | {r['three_nets']:.0f} us "
          f"| actor + both critics per step | {r['segment'] / r['three_nets']:.2f} |")
    print(f"| frozen numpy actor, one observation | {r['actor']:.0f} us | {r['three_nets']:.0f} us "
          f"| actor + both critics | {r['actor'] / r['three_nets']:.2f} |")
    bare = bare_gemms_ms(args.repeats)
    print(f"| PPO minibatch of {MINIBATCH}, bare GEMMs only (torch.mm, no autograd, loss or optimiser) | {bare:.2f} ms "
          f"| {fused:.2f} ms | the whole fused minibatch | {bare / fused:.2f} |")
    gflop = minibatch_gflop()
    rate = gflop / (fused / 1e3)
    cores = os.cpu_count() or 1
    torch.set_num_threads(cores)
    peak = gemm_peak_gflops(args.repeats)
    torch.set_num_threads(args.threads)
    print(f"| PPO minibatch, achieved rate ({gflop * 1e3:.1f} MFLOP at {args.threads} thread(s)) | {rate:.1f} GFLOP/s "
          f"| {peak:.1f} GFLOP/s | 1024^3 GEMM on {cores} threads | {rate / peak:.2f} |")
    t = whole_update_s(args)
    for name in ("threaded, update_threads 2", "sequential, 2 intra-op threads"):
        print(f"| PPOLag update, {args.update_samples} samples x {args.update_passes} passes, {name} "
              f"| {t[name]:.2f} s | {t['sequential, 1 thread']:.2f} s | sequential, 1 thread "
              f"| {t[name] / t['sequential, 1 thread']:.2f} |")
    passes = 16  # a PPOLag update of the driving task stops after about 16 of its 40 passes (DESIGN.md)
    floor = 4096 / MINIBATCH * passes * gflop / peak
    print(f"\nan update of 4,096 samples x {passes} passes needs >= {floor:.2f} s at the GEMM peak "
          f"({4096 / MINIBATCH * passes * gflop:.0f} GFLOP)")
    print(f"threaded update gives the same weights as one thread: {t['identical']}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
