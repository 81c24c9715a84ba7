"""How far P3O's first updates move the policy, per form of its cost term and cost limit, from a run's own settings.

    python benchmarks/learning/p3o_first_update.py --form published --cost-limit 1 --out runs/p3o_kl/published-d1

Reads the training run's `config.json` (`--run`, default real_2core's P3O seed 0: every setting, scenario list and
seed as it ran). Where that run is not on this machine, the config is built as the harness builds the training cell
of P3O seed 0 from `--preset` (default real_2core): its settings and the training side of the real WOMD split
(`scene_split("shared:womd", 0.2, 0)`). Only the form (`--form`), the KL stop (`--kl-stop`), kappa, the cost limit
and the length (`--epochs`, default 2) change; it trains, then prints each epoch's KL, passes, actor loss and
episode cost. The first epoch's rollout is the same in every call (same seed, same initial weights), so the first
row compares the update alone. The first call converts the training scenes into the shared cache `sumo_nets/`.

`--dump-rollout PATH` saves what the first epoch's update consumed (`FirstRolloutDump`: the batch, the GAE
advantages before normalisation, Jc, d, the initial and updated networks, the KL, the torch RNG state). `--omnisafe`
(implies the dump, at OUT/first_rollout.pt unless given) then replays this project's two forms on that rollout
(`replay_update`; the form that trained must give its KL exactly) and runs OmniSafe 0.5.0's own P3O `_update()` on
it in the OmniSafe peer venv (`benchmarks/peers/omnisafe_peer/p3o_update.py`), and prints the KLs in one table:

    python benchmarks/learning/p3o_first_update.py --cost-limit 1 --epochs 1 --omnisafe --out runs/p3o_omni/omnisafe-d1
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd
import torch

from srpl_sumo.algos import TrainConfig, train
from srpl_sumo.algos.algo_configs import KL_STOPS, P3O_FORMS
from srpl_sumo.algos.core.buffer import RolloutBatch
from srpl_sumo.algos.core.trainer import Trainer, make_learner, planned_epochs
from srpl_sumo.utils.io import atomic_write, atomic_write_text

RUN = Path("reports/real_2core/cells/train-womd-p3o-base-s0/run")
COLUMNS = ["env_steps", "charts/kl", "charts/update_passes", "losses/actor", "costs/episode_cost", "costs/jc"]
PEER_SCRIPT = Path(__file__).resolve().parents[1] / "peers" / "omnisafe_peer" / "p3o_update.py"
BATCH_FIELDS = RolloutBatch._fields
"""obs, act, logp, adv_r (standardised), adv_c (centred), target_r, target_c: what `PPO.update` reads."""


def preset_config(preset: str, seed: int = 0) -> TrainConfig:
    """P3O seed `seed`'s TrainConfig as `harness.work.train_cell` builds it for a real preset (its first trained
    dataset's scene split, training side, in split order; the data cell's screening is left to the env)."""
    from srpl_sumo.harness.scene_split import scene_split
    from srpl_sumo.harness.spec import PRESETS

    spec = PRESETS[preset]
    data = spec.trained_datasets[0]
    split = scene_split(data.source, data.val_fraction, spec.split_seed, cache=Path("sumo_nets") / "scene_keys.json")
    env = {"scenarios": [str(f) for f in split.train], "traffic": spec.traffic, "cache_root": "sumo_nets",
           **({} if spec.rules == "paper" else {"rules": spec.rules}),
           **({} if spec.task == "paper" else {"task": spec.task})}
    return TrainConfig(algo="p3o", seed=seed, total_steps=spec.total_steps, steps_per_epoch=spec.steps_per_epoch,
                       num_workers=spec.num_workers, hidden_sizes=tuple(spec.hidden_sizes), env_kwargs=env,
                       **dict(spec.train_overrides or {}))


def _cpu_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().clone() for k, v in module.state_dict().items()}


class FirstRolloutDump:
    """Saves the first update's inputs and result, so that another library's update can be given the very same
    rollout: the trainer and its learner stay as they are, only their `collect` and `update` are wrapped (on the
    instances) for the first epoch, so a run with the dump trains bit-identically to one without.

    The file (torch.save, loadable with weights_only=True) holds the `RolloutBatch` fields as the update got them
    (`obs` .. `target_c`), `adv_r_raw` / `adv_c_raw` (GAE before standardising / centring, flattened in the
    batch's order), `logp_torch` (the initial actor's log-probs recomputed by torch: the reference for another
    library's actor, where `logp` is the rollout's float32 numpy one), `jc`, `cost_limit`, `actor_lr` (the rate of
    this update), `act_low` / `act_high`, `actor` / `reward_critic` / `cost_critic` (initial state dicts) and
    their `*_after` state dicts, `info` (the update's diagnostics, `charts/kl` the KL(old || new) over the whole
    batch after it), `torch_rng_state` (the generator when the update began: its minibatch shuffles) and
    `train_config` (the run's TrainConfig as JSON text).
    """

    def __init__(self, trainer: Trainer, path: Path) -> None:
        if trainer.epoch != 0:
            raise ValueError(f"{trainer.run_dir}: resumes at epoch {trainer.epoch}; --dump-rollout needs the first "
                             "epoch (give a new --out)")
        self.trainer, self.path, self.done = trainer, Path(path), False
        self._buf: Any = None
        self._collect, self._update = trainer.collector.collect, trainer.learner.update
        trainer.collector.collect = self.collect
        trainer.learner.update = self.update

    def collect(self, *args: Any, **kwargs: Any) -> Any:
        buf, stats = self._collect(*args, **kwargs)
        if not self.done:
            self._buf = buf
        return buf, stats

    def update(self, batch: RolloutBatch, jc: float) -> dict[str, float]:
        if self.done:
            return self._update(batch, jc)
        learner, cfg = self.trainer.learner, self.trainer.config
        out: dict[str, Any] = {k: getattr(batch, k).detach().cpu().clone() for k in BATCH_FIELDS}
        out["adv_r_raw"] = torch.as_tensor(self._buf.adv_r.reshape(-1), dtype=torch.float64)
        out["adv_c_raw"] = torch.as_tensor(self._buf.adv_c.reshape(-1), dtype=torch.float64)
        with torch.no_grad():
            out["logp_torch"] = learner.actor.log_prob(learner.actor(batch.obs), batch.act).cpu()
        out.update({name: _cpu_state(getattr(learner, name)) for name in ("actor", "reward_critic", "cost_critic")})
        out.update({"jc": float(jc), "cost_limit": float(learner.cost_limit), "actor_lr": learner.actor_lr,
                    "act_low": torch.as_tensor(self.trainer.collector.act_low).clone(),
                    "act_high": torch.as_tensor(self.trainer.collector.act_high).clone(),
                    "torch_rng_state": torch.get_rng_state(), "train_config": json.dumps(cfg.to_dict(), default=str),
                    "epoch": self.trainer.epoch})
        info = self._update(batch, jc)
        out.update({f"{name}_after": _cpu_state(getattr(learner, name))
                    for name in ("actor", "reward_critic", "cost_critic")})
        out["info"] = {k: float(v) for k, v in info.items()}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, lambda tmp: torch.save(out, tmp))
        self.done, self._buf = True, None
        return info


def load_rollout(path: str | os.PathLike) -> dict[str, Any]:
    """A `FirstRolloutDump` file (tensors, floats and strings only)."""
    return torch.load(Path(path), map_location="cpu", weights_only=True)


def replay_update(rollout: dict[str, Any], form: str | None = None, rng_state: torch.Tensor | None = None,
                  order: torch.Tensor | None = None, **algo_changes: Any) -> dict[str, Any]:
    """This project's update of P3O `form` (default: the run's) on a dumped first rollout, from its initial
    weights with fresh optimisers at the dumped rate and, unless `rng_state` is given, the dumped RNG state: for
    the run's own form the trainer's update again (same floats), for the other the step it would have taken.
    `order` (passes, n): visit the samples of pass k in row k's order instead of the update's own shuffle (another
    library's order; the update then stops after at most that many passes). Returns the update's diagnostics,
    `actor_steps`, and the updated actor's state dict (`actor_after`)."""
    cfg = TrainConfig.from_dict(json.loads(rollout["train_config"]))
    changes = {**({"form": form} if form is not None else {}), **algo_changes}
    if order is not None:  # no pass beyond the order's rows
        changes["update_iters"] = min(changes.get("update_iters", cfg.algo_config.update_iters), order.shape[0])
    cfg = dataclasses.replace(cfg, algo_config=dataclasses.replace(cfg.algo_config, **changes))
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    learner = make_learner(cfg, rollout["obs"].shape[1], rollout["act"].shape[1])
    for name in ("actor", "reward_critic", "cost_critic"):
        getattr(learner, name).load_state_dict(rollout[name])
    learner.schedule_actor_lr(int(rollout["epoch"]), planned_epochs(cfg))
    if abs(learner.actor_lr - rollout["actor_lr"]) > 1e-12:
        raise ValueError(f"replay: actor rate {learner.actor_lr!r}, the run's update had {rollout['actor_lr']!r}")
    batch = RolloutBatch(*(rollout[k].to(learner.device) for k in BATCH_FIELDS))
    with torch.random.fork_rng(devices=[]), _fixed_order(order):
        torch.set_rng_state(rollout["torch_rng_state"] if rng_state is None else rng_state)
        info = learner.update(batch, rollout["jc"])
    n, mb = batch.obs.shape[0], min(cfg.algo_config.minibatch_size, batch.obs.shape[0])
    steps = info.get("charts/update_minibatches", info["charts/update_passes"] * -(-n // mb))
    return {**{k: float(v) for k, v in info.items()}, "actor_steps": round(steps), "form": cfg.algo_config.form,
            "actor_after": _cpu_state(learner.actor)}


def max_abs_diff(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    """Largest |difference| of any entry of two state dicts with the same keys."""
    return max(float((a[k] - b[k]).abs().max()) for k in a)


@contextlib.contextmanager
def _fixed_order(order: torch.Tensor | None) -> Iterator[None]:
    """While active, PPO's passes take their minibatches from `order`'s rows (one row per pass) instead of a
    fresh shuffle; None: a no-op."""
    if order is None:
        yield
        return
    from srpl_sumo.algos import ppo

    rows = iter(order)

    def minibatches(size: int, minibatch_size: int, device: Any = "cpu", **_: Any) -> Iterator[torch.Tensor]:
        perm = next(rows).to(device)
        if perm.shape[0] != size:
            raise ValueError(f"order: rows of {perm.shape[0]} samples, the batch has {size}")
        for start in range(0, size, minibatch_size):
            yield perm[start:start + minibatch_size]

    original, ppo.minibatches = ppo.minibatches, minibatches
    try:
        yield
    finally:
        ppo.minibatches = original


def run_omnisafe_peer(rollout_path: Path, out_json: Path, python: Path) -> dict[str, Any]:
    """OmniSafe 0.5.0's own P3O `_update()` on the dumped rollout, in the peer venv; its result JSON."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.run([str(python), str(PEER_SCRIPT), str(rollout_path), str(out_json)], env=env,
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{PEER_SCRIPT.name} exited {proc.returncode}:\n{proc.stdout[-2000:]}\n"
                           f"{proc.stderr[-4000:]}")
    return json.loads(out_json.read_text(encoding="utf-8"))


def side_by_side(rollout: dict[str, Any], omnisafe: dict[str, Any] | None, shuffle_seeds: int = 0) -> pd.DataFrame:
    """One row per update of the first rollout: this project's two forms (replayed; the run's own form must give
    the run's KL exactly), `shuffle_seeds` more replays of the OmniSafe form under other minibatch shuffles (what
    the shuffle order alone moves the KL), the OmniSafe form in OmniSafe's own minibatch order (with the largest
    |diff| of its updated actor from OmniSafe's, `actor_vs_omnisafe`), and OmniSafe's own update."""
    cfg = json.loads(rollout["train_config"])
    own = cfg["algo_config"]["form"]
    d = rollout["cost_limit"]

    def row(update: str, r: dict[str, Any], **extra: Any) -> dict[str, Any]:
        return {"update": update, "d": d, "kl": r["charts/kl"], "passes": r["charts/update_passes"],
                "actor_steps": r["actor_steps"], "actor_loss": r["losses/actor"], **extra}

    rows = []
    for form in (own, *[f for f in P3O_FORMS if f != own]):
        r = replay_update(rollout, form)
        if form == own and r["charts/kl"] != rollout["info"]["charts/kl"]:
            raise RuntimeError(f"replay of the run's own form gave KL {r['charts/kl']!r}, the run "
                               f"{rollout['info']['charts/kl']!r}: the replay is not the trainer's update")
        rows.append(row(f"srpl-sumo, {form} form", r))
    for k in range(shuffle_seeds):
        gen_state = torch.Generator().manual_seed(1000 + k).get_state()
        rows.append(row(f"srpl-sumo, omnisafe form, shuffle seed {1000 + k}",
                        replay_update(rollout, "omnisafe", rng_state=gen_state)))
    if omnisafe is not None and omnisafe.get("tensors"):
        peer = torch.load(omnisafe["tensors"], map_location="cpu", weights_only=True)
        r = replay_update(rollout, "omnisafe", order=peer["minibatch_order"])
        rows.append(row("srpl-sumo, omnisafe form, OmniSafe's minibatch order", r,
                        actor_vs_omnisafe=max_abs_diff(r["actor_after"], peer["actor_after"])))
    if omnisafe is not None:
        rows.append({"update": f"OmniSafe {omnisafe['omnisafe_version']} P3O._update", "d": d,
                     "kl": omnisafe["kl"], "passes": omnisafe["passes"], "actor_steps": omnisafe["actor_steps"],
                     "actor_loss": omnisafe["loss_pi_mean"] + omnisafe["loss_pi_cost_mean"]})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--form", choices=P3O_FORMS, default="omnisafe", help="P3O's cost term (default: omnisafe)")
    p.add_argument("--kl-stop", choices=KL_STOPS, default="pass",
                   help="stop the passes on the whole epoch's KL after a pass (default) or also on a minibatch's")
    p.add_argument("--kappa", type=float, default=20.0, help="P3O's penalty weight (default: OmniSafe's 20)")
    p.add_argument("--cost-limit", type=float, default=3.0, help="d (default: 3, real_2core's limit)")
    p.add_argument("--epochs", type=int, default=2, help="epochs to train (default: 2)")
    p.add_argument("--run", type=Path, default=RUN, help=f"a P3O training run directory (default: {RUN})")
    p.add_argument("--preset", default="real_2core", help="where --run has no config.json: build it from this "
                   "harness preset's P3O seed 0 (default: real_2core)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--dump-rollout", type=Path, default=None, metavar="PATH",
                   help="save the first epoch's update inputs and result here (FirstRolloutDump)")
    p.add_argument("--omnisafe", action="store_true",
                   help="then run OmniSafe 0.5.0's own P3O update on that rollout and print the KLs side by side")
    p.add_argument("--omnisafe-python", default=None,
                   help="the OmniSafe peer's Python (default: $SRPL_OMNISAFE_PYTHON or .peers/omnisafe/venv)")
    p.add_argument("--shuffle-seeds", type=int, default=0,
                   help="with --omnisafe: also replay the OmniSafe form under this many other minibatch shuffles")
    args = p.parse_args(argv)
    peer = None
    if args.omnisafe:
        from srpl_sumo.utils.peers import peer_python

        try:
            peer = peer_python("omnisafe", args.omnisafe_python)
        except FileNotFoundError as e:
            print(e, file=sys.stderr)
            return 2
        if args.dump_rollout is None:
            args.dump_rollout = args.out / "first_rollout.pt"
    path = args.run / "config.json"
    try:
        if path.is_file():
            cfg = TrainConfig.from_dict(json.loads(path.read_text(encoding="utf-8")))
        else:
            print(f"{path}: not here; the config is built from preset {args.preset!r}", flush=True)
            cfg = preset_config(args.preset)
    except (OSError, ValueError, TypeError, KeyError) as e:
        print(f"{path}: {e}", file=sys.stderr)
        return 2
    if cfg.algo != "p3o":
        print(f"{path}: algo: {cfg.algo!r}, not a P3O run", file=sys.stderr)
        return 2
    algo_config = dataclasses.replace(cfg.algo_config, kappa=args.kappa, form=args.form, kl_stop=args.kl_stop)
    cfg = dataclasses.replace(cfg, total_steps=args.epochs * cfg.steps_per_epoch, cost_limit=args.cost_limit,
                              algo_config=algo_config)
    print(f"{cfg.label}, d = {cfg.cost_limit:g}, kappa = {args.kappa:g}, {len(cfg.env_kwargs.get('scenarios', []))} "
          f"training scenes, {cfg.total_steps:,} steps", flush=True)
    t0 = time.perf_counter()
    if args.dump_rollout is None:
        run = Path(train(cfg, args.out, progress=False))
    else:
        trainer = Trainer(cfg, args.out, progress=False)
        try:
            dump = FirstRolloutDump(trainer, args.dump_rollout)
        except ValueError as e:
            trainer.workers.close()
            print(e, file=sys.stderr)
            return 2
        run = Path(trainer.run())
        if not dump.done:
            print(f"{args.out}: no update ran, nothing dumped", file=sys.stderr)
            return 2
    print(pd.read_csv(run / "progress.csv")[COLUMNS].round(4).to_string(index=False))
    print(f"training: {time.perf_counter() - t0:.0f} s", flush=True)
    if args.dump_rollout is not None:
        print(f"first rollout: {args.dump_rollout}", flush=True)
    if peer is not None:
        t1 = time.perf_counter()
        omni = run_omnisafe_peer(args.dump_rollout, args.out / "omnisafe_p3o_update.json", peer)
        t2 = time.perf_counter()
        rollout = load_rollout(args.dump_rollout)
        table = side_by_side(rollout, omni, args.shuffle_seeds)
        t3 = time.perf_counter()
        atomic_write_text(args.out / "first_update_side_by_side.csv", table.to_csv(index=False))
        print(f"Jc {rollout['jc']:.4f}, d {rollout['cost_limit']:g}, {rollout['obs'].shape[0]} samples; OmniSafe's "
              f"actor log-probs vs the initial actor's: max |diff| {omni['logp_max_abs_diff']:.2e}")
        print(table.to_string(index=False, na_rep="", float_format=lambda x: f"{x:.4f}",
                              formatters={"actor_vs_omnisafe": lambda x: "" if pd.isna(x) else f"{x:.1e}"}))
        print(f"OmniSafe update: {t2 - t1:.0f} s; this project's replays: {t3 - t2:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
