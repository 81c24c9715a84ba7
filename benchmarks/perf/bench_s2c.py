"""S2C cost: inference latency (one observation, a batch of 4,096) and the added cost per env step in training.

    python benchmarks/perf/bench_s2c.py [--repeats 5] [--threads N] [--steps-per-epoch 20000] [--json out.json]

Baseline measured in the same run: a bare policy forward (156 -> [512, 256, 128] tanh -> 2, the actor's mean
network) on the same input size. Every time is the median over repeats of the mean over a block of calls.
Training overhead per env step = augment (one call per step on `--num-envs` observations, divided by
num_envs) + add_episode (one call per `--episode-len` steps) + update (one call per `--steps-per-epoch` steps,
default S2CConfig: 100 minibatch steps of 256), for the whole-history buffer and for the FIFO (the previous
scheme). Targets: <= 0.1 ms for one observation, <= 5 ms for 4,096. The last line pours `--history-states`
labelled states into a default history buffer and prints what it keeps and its memory.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from srpl_sumo.srpl import S2CConfig, SRPLAugmenter
from srpl_sumo.utils.io import atomic_write_json
from srpl_sumo.utils.provenance import versions
from timing import median_per_call_s

OBS_DIM = 156


def _median_time_s(fn, calls: int, repeats: int) -> float:
    return median_per_call_s(fn, calls, repeats, warmup=max(2, calls // 10))


def _policy_net() -> nn.Module:
    layers, width = [], OBS_DIM
    for h in (512, 256, 128):
        layers += [nn.Linear(width, h), nn.Tanh()]
        width = h
    return nn.Sequential(*layers, nn.Linear(width, 2)).eval()


def run(repeats: int, steps_per_epoch: int, episode_len: int, num_envs: int, seed: int) -> list[dict]:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    policy = _policy_net()
    aug = SRPLAugmenter(OBS_DIM, S2CConfig(), seed=seed)
    one = torch.rand(1, OBS_DIM)
    big = torch.rand(4096, OBS_DIM)
    envs = torch.rand(num_envs, OBS_DIM)

    def policy_fwd(x):
        with torch.no_grad():
            return policy(x)

    def eager_no_grad(x):
        with torch.no_grad():
            return aug.target.probs(x)

    def eager_inference(x):
        with torch.inference_mode():
            return aug.target.probs(x)

    def timed(fn, calls):
        return _median_time_s(fn, calls, repeats)

    base_one = timed(lambda: policy_fwd(one), 2000)
    base_big = timed(lambda: policy_fwd(big), 10)
    rows = [
        _row("policy forward, 1 obs (baseline)", base_one, base_one),
        _row("S2C features, 1 obs (augmenter: numpy path)", timed(lambda: aug.features(one), 2000), base_one, 1e-4),
        _row("S2C augment, 1 obs (probs + cat)", timed(lambda: aug.augment(one), 2000), base_one, 1e-4),
        _row("  ref: S2C eager torch no_grad, 1 obs", timed(lambda: eager_no_grad(one), 2000), base_one),
        _row("  ref: S2C eager torch inference_mode, 1 obs", timed(lambda: eager_inference(one), 2000), base_one),
        _row("policy forward, 4096 obs (baseline)", base_big, base_big),
        _row("S2C features, 4096 obs (augmenter: torch no_grad)", timed(lambda: aug.features(big), 10), base_big,
             5e-3),
    ]

    episode_obs = rng.random((episode_len, OBS_DIM)).astype(np.float32)
    episode_costs = (rng.random(episode_len) < 0.02).astype(np.float64)
    augment_s = timed(lambda: aug.augment(envs), 1000) / num_envs
    rows.append(_row(f"train: augment per env step ({num_envs} env(s) per call)", augment_s, base_one))
    for kind in ("fifo", "history"):  # fifo = the previous scheme, the baseline of the history buffer's costs
        fill = SRPLAugmenter(OBS_DIM, S2CConfig(buffer=kind), seed=seed)
        while len(fill.buffer) < fill.config.min_buffer_size:
            fill.add_episode(episode_obs, episode_costs, truncated=False)
        add_s = timed(lambda f=fill: f.add_episode(episode_obs, episode_costs, truncated=True), 50)
        update_s = statistics.median(_timed(fill.update) for _ in range(repeats))
        per_step = augment_s + add_s / episode_len + update_s / steps_per_epoch
        rows += [
            _row(f"train [{kind}]: add_episode ({episode_len} steps), per step", add_s / episode_len, base_one),
            _row(f"train [{kind}]: update() = {update_s * 1e3:.0f} ms per round, per step ({steps_per_epoch} "
                 "steps/epoch)", update_s / steps_per_epoch, base_one),
            _row(f"train [{kind}]: added cost per env step (sum)", per_step, base_one),
        ]
    return rows


def history_memory(states: int, episode_len: int, cost_rate: float, seed: int) -> str:
    """Fill a default HistoryBuffer with `states` labelled states (episodes ending in a violation with
    probability `cost_rate` per step) and report what it keeps and what it holds in memory."""
    from srpl_sumo.srpl import HistoryBuffer, steps_to_cost_labels

    rng = np.random.default_rng(seed)
    cfg = S2CConfig()
    buf = HistoryBuffer(cfg.bin_capacity, OBS_DIM, cfg.n_bins, seed)
    obs = rng.random((episode_len, OBS_DIM)).astype(np.float32)
    for _ in range(states // episode_len):
        costs = (rng.random(episode_len) < cost_rate).astype(np.float64)
        buf.add(obs, steps_to_cost_labels(costs, cfg.horizon, cfg.bin_size))
    near = buf.seen[:-1].sum()
    kept_near = min(near, sum(min(int(n), cfg.bin_capacity) for n in buf.seen[:-1]))
    return (f"history buffer after {int(buf.seen.sum())} states ({episode_len}-step episodes, cost rate "
            f"{cost_rate}): {len(buf)} stored, {buf.nbytes / 2**20:.1f} MiB; near-violation states (bins < "
            f"{cfg.n_bins - 1}) kept {kept_near}/{int(near)}; far bin {int(buf._stored[-1])}/{int(buf.seen[-1])}; "
            f"bound {cfg.n_bins * cfg.bin_capacity * OBS_DIM * 2 / 2**20:.0f} MiB")


def _row(what: str, seconds: float, base_s: float, target_s: float | None = None) -> dict:
    return {"what": what, "s": seconds, "base": base_s, "target": target_s}


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _table(rows: list[dict]) -> str:
    out = ["| measurement | median (us) | x baseline | target | ok |", "|---|---:|---:|---:|:-:|"]
    for r in rows:
        target = "" if r["target"] is None else f"<= {r['target'] * 1e6:.0f}"
        ok = "" if r["target"] is None else ("yes" if r["s"] <= r["target"] else "NO")
        out.append(f"| {r['what']} | {r['s'] * 1e6:.1f} | {r['s'] / r['base']:.2f} | {target} | {ok} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's choice)")
    p.add_argument("--steps-per-epoch", type=int, default=20_000)
    p.add_argument("--episode-len", type=int, default=200)
    p.add_argument("--num-envs", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--history-states", type=int, default=1_000_000,
                   help="states to pour into the history buffer for its memory line (0: skip)")
    p.add_argument("--history-cost-rate", type=float, default=0.005,
                   help="per-step probability of a violation in those states' episodes")
    p.add_argument("--json", type=Path, default=None, help="also write the rows and versions here")
    args = p.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    rows = run(args.repeats, args.steps_per_epoch, args.episode_len, args.num_envs, args.seed)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), repeats {args.repeats}, "
          f"seed {args.seed}")
    print(_table(rows))
    memory = history_memory(args.history_states, 150, args.history_cost_rate, args.seed) if args.history_states else ""
    if memory:
        print(memory)
    if args.json is not None:
        atomic_write_json(args.json, {"args": vars(args), "versions": versions(),
                                      "threads": torch.get_num_threads(), "rows": rows,
                                      "history_memory": memory})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
