"""A CleanRL-style single-file PPO-Lagrangian on `gymnasium.make_vec`, with `RecordEpisodeStatistics`.

    python examples/cleanrl_ppo_lag.py --steps 4096 --scenarios ../shared/scenarios/womd_gpudrive

The whole algorithm reads top to bottom: `gymnasium.make_vec("srpl_sumo/ScenarioDriving-v0",
vectorization_mode="async")` (one process, so one SUMO, per env; SAME_STEP autoreset, so a finished
episode's last info is `infos["final_info"]`), Gymnasium's `RecordEpisodeStatistics` and
`NormalizeObservation` on each env, a Gaussian actor with a reward critic and a cost critic, GAE on both,
the PPO clip on the Lagrangian advantage (A_r - lambda A_c) / (1 + lambda), and lambda <- max(0, lambda +
lr_lambda (Jc - d)) with Jc the mean cost of the episodes that ended in the rollout. Truncation is
treated as an end (as CleanRL does). The per-step cost is `info["cost"]`; the env's own summary
(`info["episode_summary"]`) gives the outcome beside the wrapper's `info["episode"]`.

Prints one line per update, e.g.:

    update 1  steps 1024  sps 131  episodes 9  return 2.11  cost 2.22  SR 0.000  lambda 0.000
    update 4  steps 4096  sps 128  episodes 12  return 1.57  cost 2.00  SR 0.083  lambda 0.000
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from _common import add_common_args
from torch import nn

import srpl_sumo  # noqa: F401  (registers srpl_sumo/ScenarioDriving-v0)


class Agent(nn.Module):
    """Gaussian actor (state-independent log std), reward critic, cost critic: three 64-64 tanh MLPs."""

    def __init__(self, obs_dim: int, act_dim: int) -> None:
        super().__init__()

        def mlp(out: int) -> nn.Sequential:
            return nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, out))

        self.actor, self.critic_r, self.critic_c = mlp(act_dim), mlp(1), mlp(1)
        self.log_std = nn.Parameter(torch.full((act_dim,), -0.5))

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.actor(obs), self.log_std.exp())


def step_values(infos: dict, key: str, n: int) -> np.ndarray:
    """`key` of each env's step info: the live one, or the final info of an env that just reset."""
    out = np.zeros(n)
    for src in (infos.get("final_info", {}), infos):
        if key in src:
            mask = src[f"_{key}"]
            out[mask] = np.asarray(src[key], dtype=np.float64)[mask]
    return out


def gae(rew, val, next_val, done, gamma: float, lam: float) -> np.ndarray:
    """Generalised advantage estimates over (T, N) arrays; `done[t]` ends the episode after step t."""
    adv, last = np.zeros_like(rew), 0.0
    for t in reversed(range(len(rew))):
        nv = next_val if t == len(rew) - 1 else val[t + 1]
        delta = rew[t] + gamma * nv * (1 - done[t]) - val[t]
        last = delta + gamma * lam * (1 - done[t]) * last
        adv[t] = last
    return adv


def ppo_lag_update(agent: Agent, opt: torch.optim.Optimizer, b: dict[str, torch.Tensor], lagrange: float,
                   clip: float = 0.2, epochs: int = 10, minibatches: int = 8) -> None:
    """PPO's clipped surrogate on the Lagrangian advantage, plus both critics' squared errors."""
    for _ in range(epochs):
        for idx in torch.randperm(len(b["obs"])).chunk(minibatches):
            d = agent.dist(b["obs"][idx])
            ratio = (d.log_prob(b["act"][idx]).sum(-1) - b["logp"][idx]).exp()
            adv = (b["adv_r"][idx] - lagrange * b["adv_c"][idx]) / (1.0 + lagrange)
            pi_loss = -torch.min(ratio * adv, ratio.clamp(1 - clip, 1 + clip) * adv).mean()
            v_loss = ((agent.critic_r(b["obs"][idx]).squeeze(-1) - b["ret_r"][idx]) ** 2).mean() + \
                     ((agent.critic_c(b["obs"][idx]).squeeze(-1) - b["ret_c"][idx]) ** 2).mean()
            opt.zero_grad()
            (pi_loss + 0.5 * v_loss).backward()
            nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
            opt.step()


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_args(p, steps=4096)
    p.add_argument("--num-envs", type=int, default=2)
    p.add_argument("--num-steps", type=int, default=512, help="steps per env per rollout")
    p.add_argument("--cost-limit", type=float, default=3.0, help="d: the episode cost the constraint allows")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--lambda-lr", type=float, default=0.05)
    return p.parse_args()


def main() -> None:
    args = parse_args()
    gamma, gae_lambda = 0.99, 0.95
    torch.manual_seed(args.seed)

    envs = gym.make_vec("srpl_sumo/ScenarioDriving-v0", num_envs=args.num_envs, vectorization_mode="async",
                        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
                        wrappers=[gym.wrappers.RecordEpisodeStatistics, gym.wrappers.NormalizeObservation],
                        scenarios=args.scenarios, traffic=args.traffic, rules=args.rules, cache_root=args.cache_root)
    obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    agent = Agent(obs_dim, act_dim)
    opt = torch.optim.Adam(agent.parameters(), lr=args.lr)
    lagrange = 0.0
    T, N = args.num_steps, args.num_envs
    obs_buf, act_buf = np.zeros((T, N, obs_dim), np.float32), np.zeros((T, N, act_dim), np.float32)
    logp_buf, rew_buf, cost_buf, done_buf = (np.zeros((T, N)) for _ in range(4))
    vr_buf, vc_buf = np.zeros((T, N)), np.zeros((T, N))

    obs, _ = envs.reset(seed=args.seed)
    steps, t0, update = 0, time.perf_counter(), 0
    while steps < args.steps:
        update += 1
        ends = []
        for t in range(T):
            with torch.no_grad():
                o = torch.as_tensor(obs, dtype=torch.float32)
                d = agent.dist(o)
                a = d.sample()
                logp_buf[t] = d.log_prob(a).sum(-1).numpy()
                vr_buf[t], vc_buf[t] = agent.critic_r(o).squeeze(-1).numpy(), agent.critic_c(o).squeeze(-1).numpy()
            obs_buf[t], act_buf[t] = obs, a.numpy()
            obs, reward, term, trunc, infos = envs.step(np.clip(a.numpy(), -1.0, 1.0))
            rew_buf[t], cost_buf[t], done_buf[t] = reward, step_values(infos, "cost", N), term | trunc
            final = infos.get("final_info", {})
            for i in np.flatnonzero(final.get("_episode", np.zeros(N, bool))):
                ends.append((final["episode"]["r"][i], final["episode_summary"]["cost"][i],
                             final["episode_summary"]["success"][i]))
        steps += T * N
        with torch.no_grad():
            o = torch.as_tensor(obs, dtype=torch.float32)
            next_vr, next_vc = agent.critic_r(o).squeeze(-1).numpy(), agent.critic_c(o).squeeze(-1).numpy()
        adv_r = gae(rew_buf, vr_buf, next_vr, done_buf, gamma, gae_lambda)
        adv_c = gae(cost_buf, vc_buf, next_vc, done_buf, gamma, gae_lambda)
        ret_r, ret_c = adv_r + vr_buf, adv_c + vc_buf
        if ends:  # the Lagrange multiplier follows the constraint's violation by the episodes that ended
            lagrange = max(0.0, lagrange + args.lambda_lr * (float(np.mean([e[1] for e in ends])) - args.cost_limit))

        rollout = {"obs": obs_buf, "act": act_buf, "logp": logp_buf, "adv_r": adv_r, "adv_c": adv_c, "ret_r": ret_r,
                   "ret_c": ret_c}
        b = {k: torch.as_tensor(v.reshape((T * N,) + v.shape[2:]), dtype=torch.float32) for k, v in rollout.items()}
        b["adv_r"] = (b["adv_r"] - b["adv_r"].mean()) / (b["adv_r"].std() + 1e-8)
        b["adv_c"] = b["adv_c"] - b["adv_c"].mean()
        ppo_lag_update(agent, opt, b, lagrange)
        ret, cost, sr = (float(np.mean(col)) for col in zip(*ends)) if ends else (float("nan"),) * 3
        print(f"update {update}  steps {steps}  sps {steps / (time.perf_counter() - t0):.0f}  episodes {len(ends)}  "
              f"return {ret:.2f}  cost {cost:.2f}  SR {sr:.3f}  lambda {lagrange:.3f}", flush=True)
    envs.close()


if __name__ == "__main__":
    main()
