"""A matrix's plan before it runs: cells by kind, env steps, measured throughput, wall time and disk.

The cost model is per cell, from throughput measured on this machine: a few seconds of calibration
(one short training run per SRPL variant at the spec's network sizes, Expert episodes, conversions) or
the figures the last calibration saved. Wall time is a simulation of the runner's own schedule
(dependencies, cells started in the runner's order): on a Ray cluster of N CPUs a cell starts when its CPUs
(`num_workers` for training) are free and runs alone on them; the local backend starts up to `--workers` cells
(default: one per core) whatever their CPUs, and the cells running share the cores (`simulate_wall`).
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import math
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from srpl_sumo.harness.cells import Cell, matrix_cells
from srpl_sumo.harness.spec import SYNTHETIC_FLAVOURS, MatrixSpec
from srpl_sumo.utils.io import atomic_write_json


@dataclass(frozen=True)
class Throughput:
    """Seconds per unit of work on one core of this machine."""

    collect_s_per_step: float
    """Env stepping and acting during training, per env step."""
    update_s_per_step: dict[str, float]
    """Learner update per env step: 'base' and 'srpl' (any algorithm), and where measured per algorithm,
    '<algo>' and '<algo>+srpl' (the update's expected passes included: `expected_update_passes`). The S2C's
    own training is priced per epoch (`s2c_s_per_epoch`), not here."""
    eval_s_per_step: float
    """Env step with a deterministic policy, per step."""
    episode_steps: float
    """Mean length of the Expert's (log-replay) episodes: every evaluation episode is priced at it, as a trained
    agent drives its route to the end."""
    convert_s_per_scenario: float
    """Generation/loading plus network conversion of one scenario."""
    cell_start_s: float
    """Fixed cost of a cell (imports, SUMO start, scenario preparation)."""
    checkpoint_bytes: dict[str, int]
    """last.pt + final.pt of one training run, by variant."""
    net_bytes_per_scenario: int
    """Conversion cache per scenario."""
    scenario_bytes: int
    """One generated scenario pickle."""
    source: str = "calibration"
    agent_episode_steps: float = 0.0
    """Mean episode length of the calibration's training run (a young agent's); recorded, not priced."""
    train_start_s: float = 0.0
    """Fixed cost of a training cell beyond `cell_start_s`: its first epoch's cold scenario loads, the
    workers' start, checkpoints (0: none measured)."""
    s2c_s_per_epoch: float = 0.0
    """An SRPL agent's S2C training per learner epoch: a fixed number of minibatches (`S2CConfig.updates_per_epoch`)
    whatever the epoch's size, so it is priced per epoch, not per step."""

    def update_s(self, algo: str | None, srpl: bool) -> float:
        key = "srpl" if srpl else "base"
        return self.update_s_per_step.get(f"{algo}+{key}" if srpl else str(algo), self.update_s_per_step[key])

    def train_s(self, total_steps: int, srpl: bool, num_workers: int, algo: str | None = None,
                update_factor: float = 1.0, epochs: int = 0) -> float:
        """Wall time of a run alone on `num_workers` cores: collection spreads over the workers, the update
        and the S2C do not. `update_factor`: the run's mean update passes over the calibrated mean
        (`late_update_factor`); `epochs`: learner epochs, each paying `s2c_s_per_epoch` when `srpl`."""
        return (self.cell_start_s + self.train_start_s + (epochs * self.s2c_s_per_epoch if srpl else 0.0)
                + total_steps * (self.collect_s_per_step / max(1, num_workers)
                                 + self.update_s(algo, srpl) * update_factor))


def cell_seconds(cell: Cell, spec: MatrixSpec, tp: Throughput, data_jobs: int = 1, cpus: int | None = None) -> float:
    """Estimated wall time of one cell on `num_workers` (training), `data_jobs` (data) or one core, no more
    than `cpus` of them running at once."""
    p = cell.params
    cap = cpus or 1 << 30
    if cell.kind == "data":
        scenarios = int(p["train_count"]) + int(p["val_count"])
        return tp.cell_start_s + scenarios * tp.convert_s_per_scenario / min(max(1, data_jobs), cap)
    if cell.kind == "train":
        return tp.train_s(int(p["total_steps"]), bool(p["srpl"]), min(int(p["num_workers"]), cap), p.get("algo"),
                          *_train_factor_epochs(p))
    if cell.kind == "eval":
        return tp.cell_start_s + int(p["count"]) * tp.episode_steps * tp.eval_s_per_step
    if cell.kind == "obs":
        return tp.cell_start_s + spec.dataset(p["dataset"]).val_count * tp.episode_steps * tp.eval_s_per_step
    return tp.cell_start_s  # stab: forward passes only


def _train_factor_epochs(p: Mapping[str, Any]) -> tuple[float, int]:
    """A training cell's (`late_update_factor`, learner epochs): what `Throughput.train_s` needs beyond steps."""
    steps, epoch = int(p["total_steps"]), int(p["steps_per_epoch"])
    return (late_update_factor(str(p["algo"]), p.get("overrides") or {}, epoch, steps),
            max(1, math.ceil(steps / max(1, epoch))))


def cell_cpu_seconds(cell: Cell, spec: MatrixSpec, tp: Throughput) -> float:
    """CPU time of one cell (core-seconds): what it costs when it shares cores with other cells. A training
    run's collection is the same work on one worker or four; a data cell's conversions the same on any jobs."""
    if cell.kind == "train":
        p = cell.params
        return tp.train_s(int(p["total_steps"]), bool(p["srpl"]), 1, p.get("algo"), *_train_factor_epochs(p))
    return cell_seconds(cell, spec, tp, 1)


def cell_work(cell: Cell, spec: MatrixSpec) -> tuple[int, int]:
    """(training env steps, evaluation episodes) a cell does (what the progress display counts)."""
    p = cell.params
    if cell.kind == "train":
        return int(p["total_steps"]), 0
    if cell.kind == "eval":
        return 0, int(p["count"])
    if cell.kind == "obs":
        return 0, spec.dataset(p["dataset"]).val_count
    return 0, 0


def cell_cpus(cell: Cell, data_jobs: int = 1) -> int:
    """CPUs a cell occupies: a training cell one per environment, a data cell one per conversion job."""
    if cell.kind == "train":
        return int(cell.params.get("num_workers", 1))
    return max(1, int(data_jobs)) if cell.kind == "data" else 1


def simulate_wall(cells: Sequence[Cell], seconds: Mapping[str, float], cpus: int, data_jobs: int = 1,
                  slots: int | None = None, cpu_seconds: Mapping[str, float] | None = None) -> float:
    """Wall time of the runner's greedy schedule on `cpus` CPUs.

    Without `slots` (Ray): a cell starts when its CPUs are free and takes `seconds`. With `slots` (the local
    backend): up to `slots` cells run at once whatever their CPUs, sharing the cores: a cell alone would keep
    `cpu_seconds / seconds` cores busy (a training run's serial update leaves its workers' cores idle, which a
    neighbour fills), and when the running cells want more than `cpus` each slows by the same factor."""
    if slots is None:
        need = {c.cell_id: min(cpus, cell_cpus(c, data_jobs)) for c in cells}
        pending, done, running = list(cells), set(), []
        free, now = cpus, 0.0
        while pending or running:
            for c in list(pending):
                if need[c.cell_id] <= free and all(d in done for d in c.deps):
                    pending.remove(c)
                    free -= need[c.cell_id]
                    heapq.heappush(running, (now + seconds[c.cell_id], c.cell_id))
            if not running:
                break
            now, cid = heapq.heappop(running)
            done.add(cid)
            free += need[cid]
        return now
    work = cpu_seconds or seconds
    busy = {c.cell_id: max(1e-9, work[c.cell_id]) / max(1e-9, seconds[c.cell_id]) for c in cells}
    pending, done, left = list(cells), set(), {}  # left: each running cell's remaining fraction of its work
    now = 0.0
    while pending or left:
        for c in list(pending):
            if len(left) < slots and all(d in done for d in c.deps):
                pending.remove(c)
                left[c.cell_id] = 1.0
        if not left:
            break
        slow = max(1.0, sum(busy[cid] for cid in left) / cpus)
        rate = {cid: 1.0 / (max(1e-9, seconds[cid]) * slow) for cid in left}  # fraction per second
        first = min(left, key=lambda cid: left[cid] / rate[cid])
        dt = left[first] / rate[first]
        now += dt
        for cid in list(left):
            left[cid] -= dt * rate[cid]
            if cid == first or left[cid] <= 1e-12:
                del left[cid]
                done.add(cid)
    return now


# ----------------------------------------------------------------------------- calibration
def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _last_row(csv: Path) -> dict[str, float]:
    lines = csv.read_text(encoding="utf-8").splitlines()
    return {k: float(v) if v else float("nan") for k, v in zip(lines[0].split(","), lines[-1].split(","))}


PPO_EXPECTED_PASSES = 16
"""Passes a PPO-family update makes on average before its KL early stop, for epochs of up to 2,000 samples
(of PPO's 40; P3O's 10 are all made): the mean of `charts/update_passes` over real runs. Passes rise as the
actor's rate decays, so one early epoch of calibration would see far fewer."""
PPO_PASSES_EPOCH_EXPONENT = 0.3
"""Larger epochs stop sooner (more minibatch steps per pass): passes ~ PPO_EXPECTED_PASSES x (2,000 /
epoch)^0.3, fitted to the measured means, 15-16 at 2,000 samples and 8-9 at 20,000 (DESIGN.md)."""


def expected_update_passes(algo_config: Any, ppo_family: bool, epoch_samples: int = 2_000) -> float:
    """Minibatch passes over the epoch's data an update makes, on average over a run."""
    iters = float(algo_config.update_iters)
    if not ppo_family:
        return iters
    scale = (2_000 / max(epoch_samples, 2_000)) ** PPO_PASSES_EPOCH_EXPONENT
    return min(iters, PPO_EXPECTED_PASSES * scale)


LATE_PASSES_SCALE = 0.06
LATE_PASSES_EXPONENT = 2.17
"""Passes late in a PPO-family run, at 20,000-sample epochs: a x f^-k with f the actor's remaining rate fraction
(linear decay to 0), capped at `update_iters`: as the rate decays the KL early stop fires later, then not at all.
Fitted to issue 29's two measurements of a 1.2M-step PPOLag run (60 epochs): 19 s of update at 1.06M (f = 0.117,
about 6 of 40 passes at the end's 3 s a pass) and 114-120 s (all 40) over its last epochs."""


def late_update_factor(algo: str, overrides: Mapping[str, Any], steps_per_epoch: int, total_steps: int) -> float:
    """A training run's mean update passes over `expected_update_passes` (the calibration's): each epoch makes
    max(expected, a x f^-k) passes (`LATE_PASSES_SCALE`, scaled with the epoch size as the expected passes are),
    so late epochs cost more. 1 where the rate does not decay or all passes are made anyway (P3O, the trust-region
    family)."""
    from srpl_sumo.algos import PPOConfig, TrainConfig

    try:
        cfg = TrainConfig(algo=algo, **{k: v for k, v in dict(overrides).items() if k not in ("s2c", "env_kwargs")})
    except (TypeError, ValueError):
        return 1.0
    algo_cfg = cfg.algo_config
    ppo = isinstance(algo_cfg, PPOConfig)
    base = expected_update_passes(algo_cfg, ppo, steps_per_epoch)
    iters = float(algo_cfg.update_iters)
    if not ppo or base >= iters or not getattr(algo_cfg, "linear_lr_decay", False):
        return 1.0
    epochs = max(1, math.ceil(total_steps / max(1, steps_per_epoch)))
    scale = LATE_PASSES_SCALE * (20_000 / max(steps_per_epoch, 2_000)) ** PPO_PASSES_EPOCH_EXPONENT
    f = 1.0 - np.arange(epochs) / epochs  # the rate fraction each epoch updates with
    passes = np.minimum(iters, np.maximum(base, scale * f ** -LATE_PASSES_EXPONENT))
    return float(passes.mean() / base)


def _update_s_per_step(algo: str, spec: MatrixSpec, obs_dim: int, act_dim: int, samples: int) -> float:
    """One algorithm's update per env step at the spec's sizes: one update of `samples` random samples timed
    with 1 and with 2 passes (KL early stop off), the difference being one pass, extrapolated to the
    expected passes. A synthetic batch costs what a real one does: the work depends on shapes only."""
    import torch

    from srpl_sumo.algos import PPOConfig, TrainConfig
    from srpl_sumo.algos.core.buffer import random_batch
    from srpl_sumo.algos.core.trainer import make_learner

    overrides = {k: v for k, v in spec.train_overrides.items() if k != "s2c"}  # the S2C is timed in the run
    base_cfg = TrainConfig(algo=algo, hidden_sizes=spec.hidden_sizes, torch_threads=1, **overrides)
    ppo_family = isinstance(base_cfg.algo_config, PPOConfig)
    batch = random_batch(samples, obs_dim, act_dim)
    times = []
    for passes in (1, 2):
        extra = {"update_iters": passes, **({"target_kl": 1e9} if ppo_family else {})}
        cfg = dataclasses.replace(base_cfg, algo_config=dataclasses.replace(base_cfg.algo_config, **extra))
        torch.manual_seed(0)
        learner = make_learner(cfg, obs_dim, act_dim)
        t0 = time.perf_counter()
        learner.update(batch, jc=2.0)
        times.append(time.perf_counter() - t0)
    per_pass = max(times[1] - times[0], 0.0)
    fixed = max(times[0] - per_pass, 0.0)
    passes = expected_update_passes(base_cfg.algo_config, ppo_family, spec.steps_per_epoch)
    return (fixed + per_pass * passes) / samples


def _calibrate_train(spec: MatrixSpec, files: list[str], cache: Path, tmp: Path,
                     srpl: bool) -> tuple[float, float, int, float, float, int, float]:
    """(collect s/step, update s/step, checkpoint bytes, episode length, start s, obs_dim, S2C s/epoch) of a
    3-epoch run: the last epoch timed; start = the run's wall time beyond its epochs' steady cost."""
    from srpl_sumo.algos import TrainConfig, train
    from srpl_sumo.algos.core.trainer import load_checkpoint

    steps = 400
    cfg = TrainConfig(algo=spec.algos[0], srpl=srpl, seed=0, total_steps=3 * steps, steps_per_epoch=steps,
                      num_workers=1, hidden_sizes=spec.hidden_sizes, torch_threads=1,
                      env_kwargs={"scenarios": files, "traffic": spec.traffic, "cache_root": str(cache),
                                  **({} if spec.rules == "paper" else {"rules": spec.rules}),
                                  **({} if spec.task == "paper" else {"task": spec.task})},
                      **dict(spec.train_overrides))
    t0 = time.perf_counter()
    run = Path(train(cfg, tmp / f"train-{srpl}", progress=False))
    wall = time.perf_counter() - t0
    t = _last_row(run / "timing.csv")
    length = _last_row(run / "progress.csv").get("charts/episode_length", 0.0)
    size = (run / "checkpoints" / "last.pt").stat().st_size + (run / "final.pt").stat().st_size
    epoch_s = t["time/collect_s"] + t["time/s2c_s"] + t["time/update_s"]
    obs_dim = int(load_checkpoint(run / "final.pt")["obs_dim"])
    return (t["time/collect_s"] / steps, t["time/update_s"] / steps, size,
            0.0 if math.isnan(length) else length, max(0.0, wall - 3 * epoch_s), obs_dim, t["time/s2c_s"])


def _real_sample(spec: MatrixSpec) -> list[str]:
    """Three training scenes of a scene-split first dataset (real data: its conversion, traffic and episode length
    are what the run will pay, not a synthetic set's); empty otherwise."""
    d = spec.datasets[0]
    if d.split != "scene":
        return []
    from srpl_sumo.harness.scene_split import scene_split

    split = scene_split(d.source, d.val_fraction, spec.split_seed)
    return list(split.train[:3])


def calibrate(spec: MatrixSpec) -> Throughput:
    """Measure this machine on the spec's settings (about a minute): conversion, Expert episodes, a short
    training run per SRPL variant (collection rate, S2C cost, start-up) and each algorithm's update."""
    import torch

    from srpl_sumo.env.config import task_config
    from srpl_sumo.evaluation.episodes import evaluate_policy
    from srpl_sumo.net import convert
    from srpl_sumo.scenario import generate_set, load, write_scenarionet

    torch.set_num_threads(1)
    flavour = SYNTHETIC_FLAVOURS.get(spec.datasets[0].key, "womd-like")
    config = task_config(spec.task, rules=spec.rules)
    with tempfile.TemporaryDirectory(prefix="srpl-plan-") as tmp_name:
        tmp = Path(tmp_name)
        cache = tmp / "nets"
        t0 = time.perf_counter()
        real = _real_sample(spec)
        scenarios = [load(f) for f in real] if real else generate_set(flavour, 3, 12345)
        files = list(real)
        for i, sc in enumerate(scenarios):
            if not real:
                write_scenarionet(sc, tmp / f"{i}.pkl")
                files.append(str(tmp / f"{i}.pkl"))
            convert(sc, cache)
        convert_s = (time.perf_counter() - t0) / len(scenarios)
        t0 = time.perf_counter()
        df = evaluate_policy("expert", files[:1], traffic=spec.traffic, cache_root=cache, progress=False,
                             config=config)
        start_s = time.perf_counter() - t0  # one short episode: mostly the fixed cost
        t0 = time.perf_counter()
        df = evaluate_policy("expert", files * 2, traffic=spec.traffic, cache_root=cache, progress=False,
                             config=config)
        eval_s_per_step = (time.perf_counter() - t0) / max(1, int(df["length"].sum()))
        measured = {v: _calibrate_train(spec, files, cache, tmp, v) for v in sorted(set(spec.srpl))}
        base = measured.get(False, measured.get(True))
        srpl = measured.get(True, base)
        wider = max(0.0, srpl[1] - base[1])  # what SRPL's wider input adds to the learner's update, per step
        samples = min(spec.steps_per_epoch, 4096)
        update = {"base": base[1], "srpl": srpl[1]}
        for algo in spec.algos:
            u = _update_s_per_step(algo, spec, base[5], 2, samples)
            update[algo], update[f"{algo}+srpl"] = u, u + wider
        return Throughput(
            collect_s_per_step=min(m[0] for m in measured.values()),
            update_s_per_step=update, eval_s_per_step=eval_s_per_step,
            episode_steps=float(df["length"].mean()), convert_s_per_scenario=convert_s,
            cell_start_s=max(1.0, start_s), checkpoint_bytes={"base": base[2], "srpl": srpl[2]},
            net_bytes_per_scenario=_dir_bytes(cache) // len(scenarios),
            scenario_bytes=sum(Path(f).stat().st_size for f in files) // len(files),
            source=f"calibration {time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC, {os.cpu_count()} cores",
            agent_episode_steps=float(np.mean([m[3] for m in measured.values()])),
            train_start_s=float(np.mean([m[4] for m in measured.values()])),
            s2c_s_per_epoch=srpl[6] if True in measured else 0.0)


def _calibration_key(spec: MatrixSpec) -> str:
    """What the measured throughput depends on; the cost limit changes no step's or update's work."""
    overrides = {k: v for k, v in spec.train_overrides.items() if k != "cost_limit"}
    return json.dumps({"algos": list(spec.algos), "hidden": list(spec.hidden_sizes), "traffic": spec.traffic,
                       "rules": spec.rules, "overrides": overrides,
                       "epoch": spec.steps_per_epoch, "model": 3,
                       **({} if spec.task == "paper" else {"task": spec.task}),
                       **({"scenes": spec.datasets[0].source} if spec.datasets[0].split == "scene" else {})},
                      sort_keys=True)


def saved_calibration(spec: MatrixSpec, store: Path) -> Throughput | None:
    """The calibration saved in `store` (JSON) for the spec's settings, if any."""
    try:
        d = dict(json.loads(store.read_text(encoding="utf-8"))[_calibration_key(spec)])
        d["source"] = f"saved {d['source']}"
        return Throughput(**d)
    except (OSError, KeyError, TypeError, ValueError):
        return None


def load_or_calibrate(spec: MatrixSpec, store: Path, fresh: bool = False) -> Throughput:
    """The saved calibration for these settings (`store`, JSON), else a new one (saved there)."""
    tp = None if fresh else saved_calibration(spec, store)
    if tp is not None:
        return tp
    saved = json.loads(store.read_text(encoding="utf-8")) if store.is_file() else {}
    key = _calibration_key(spec)
    tp = calibrate(spec)
    saved[key] = asdict(tp)
    store.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(store, saved)
    return tp


# ----------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class Plan:
    cells: dict[str, int]
    env_steps_train: int
    eval_episodes: int
    local_cpus: int
    local_slots: int
    local_wall_s: float
    cluster_cpus: int | None
    cluster_wall_s: float | None
    checkpoint_bytes: int
    net_bytes_per_node: int
    scenario_bytes: int
    throughput: Throughput


def make_plan(spec: MatrixSpec, tp: Throughput, local_cpus: int | None = None,
              cluster_cpus: int | None = None, data_jobs: int = 1, local_slots: int | None = None) -> Plan:
    """`local_cpus`: this machine's cores (default: all); `local_slots`: cells the local backend runs at once
    (`--workers`; default: one per core, as the runner does)."""
    cells = matrix_cells(spec)

    def wall(cpus: int, slots: int | None = None) -> float:
        seconds = {c.cell_id: cell_seconds(c, spec, tp, data_jobs, cpus) for c in cells}
        work = {c.cell_id: cell_cpu_seconds(c, spec, tp) for c in cells} if slots else None
        return simulate_wall(cells, seconds, cpus, data_jobs, slots=slots, cpu_seconds=work)

    by_kind: dict[str, int] = {}
    for c in cells:
        by_kind[c.kind] = by_kind.get(c.kind, 0) + 1
    work = [cell_work(c, spec) for c in cells]
    local = local_cpus or os.cpu_count() or 1
    slots = local_slots or local
    trains = [c for c in cells if c.kind == "train"]
    scenarios = sum(d.train_count + d.val_count for d in spec.datasets)
    return Plan(cells=by_kind, env_steps_train=sum(w[0] for w in work), eval_episodes=sum(w[1] for w in work),
                local_cpus=local, local_slots=slots, local_wall_s=wall(local, slots), cluster_cpus=cluster_cpus,
                cluster_wall_s=wall(cluster_cpus) if cluster_cpus else None,
                checkpoint_bytes=sum(tp.checkpoint_bytes["srpl" if c.params["srpl"] else "base"] for c in trains),
                net_bytes_per_node=scenarios * tp.net_bytes_per_scenario,
                scenario_bytes=sum(d.train_count + d.val_count for d in spec.datasets if d.synthetic)
                * tp.scenario_bytes, throughput=tp)


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if n < 1024 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TB"


def format_plan(spec: MatrixSpec, plan: Plan) -> str:
    tp = plan.throughput
    order = ("data", "train", "obs", "eval", "stab")
    kinds = ", ".join(f"{plan.cells[k]} {k}" for k in order if k in plan.cells)
    base = 1 / (tp.collect_s_per_step + tp.update_s_per_step["base"])
    srpl = 1 / (tp.collect_s_per_step + tp.update_s_per_step["srpl"])
    lines = [f"plan for matrix `{spec.name}` (spec hash {spec.spec_hash()}): nothing is run",
             f"cells: {kinds} ({sum(plan.cells.values())} in all)"]
    lines.append(f"training env steps: {plan.env_steps_train:,} ({plan.cells.get('train', 0)} runs x "
                 f"{spec.total_steps:,}); evaluation episodes: {plan.eval_episodes:,} "
                 f"(priced at the Expert's {tp.episode_steps:.0f} steps per episode)")
    lines.append(f"throughput ({tp.source}), per core: training {base:,.0f} env steps/s baseline, "
                 f"{srpl:,.0f} SRPL (collection alone {1 / tp.collect_s_per_step:,.0f}"
                 + "".join(f"; {a} {1 / (tp.collect_s_per_step + tp.update_s(a, False)):,.0f}" for a in spec.algos
                           if a in tp.update_s_per_step)
                 + f"); evaluation "
                 f"{1 / tp.eval_s_per_step:,.0f} steps/s; conversion "
                 f"{tp.convert_s_per_scenario:.2f} s per scenario; {tp.cell_start_s:.1f} s per cell start, "
                 f"{tp.train_start_s:.1f} s more per training cell"
                 + (f"; S2C training {tp.s2c_s_per_epoch:.1f} s per epoch" if True in spec.srpl else ""))
    late = {a: late_update_factor(a, spec.train_overrides, spec.steps_per_epoch, spec.total_steps) for a in spec.algos}
    if any(v > 1.0 for v in late.values()):
        lines.append("late epochs (the actor's rate decays, KL early stopping fires later): update cost x "
                     + ", ".join(f"{a} {v:.2f}" for a, v in late.items() if v > 1.0) + " over the calibrated mean")
    lines.append(f"estimated wall time, local backend ({plan.local_cpus} cores, {plan.local_slots} cells at a time): "
                 f"{_duration(plan.local_wall_s)}")
    if plan.cluster_wall_s is not None:
        lines.append(f"estimated wall time, Ray cluster of {plan.cluster_cpus} CPUs: "
                     f"{_duration(plan.cluster_wall_s)}")
    lines.append(f"disk: checkpoints {_size(plan.checkpoint_bytes)} (last.pt + final.pt per run); converted "
                 f"nets {_size(plan.net_bytes_per_node)} per node's cache; generated scenarios "
                 f"{_size(plan.scenario_bytes)}")
    return "\n".join(lines)
