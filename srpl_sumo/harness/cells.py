"""Cells: the units a matrix run is cut into, each written atomically under `<run>/cells/<cell-id>/`.

A cell is finished when its `done.json` exists: that marker is written last, by `run_cell`, after the
cell's own outputs (each written atomically), so a killed run leaves at most the cells in progress
unfinished. A training cell resumes from its checkpoint when rerun (the trainer does it); other cells
are short and simply redone. Kinds:

- `data`: per dataset, the deterministic train/validation split (synthetic sets are generated and
  written as ScenarioNet pickles), every scenario converted through the net cache (failures listed and
  dropped), dataset statistics.
- `train`: one agent (algorithm, SRPL on/off, seed) on a dataset's training split.
- `eval`: one agent or the Expert on the first `count` validation scenarios of a dataset at a lidar
  noise level, one episode per scenario, deterministic actions -> `episodes.csv`.
- `obs`: the observations the stabilisation analysis feeds every policy (Expert drives, sampled states).
- `stab`: one agent's action outputs on those observations, clean vs noisy.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from srpl_sumo.harness.spec import SYNTHETIC_FLAVOURS, MatrixSpec
from srpl_sumo.utils.io import atomic_write_json, atomic_write_text

DONE = "done.json"
"""Marker of a finished cell."""
ERROR = "error.txt"
"""Traceback of a cell's last failure (removed when it later succeeds)."""


@dataclass(frozen=True)
class Cell:
    """One unit of work: its id names its directory; params are JSON-able; deps must finish first."""

    cell_id: str
    """Directory name under cells/ (derived from the parameters)."""
    kind: str
    """data, train, eval, obs or stab."""
    params: Mapping[str, Any] = field(default_factory=dict)
    """What the cell computes (JSON-able)."""
    deps: tuple[str, ...] = ()
    """Cells whose outputs this one reads."""


CellFn = Callable[[Cell, Path, Path, Mapping[str, Any]], Mapping[str, Any]]
"""`fn(cell, run_dir, cell_dir, context) -> result`; context carries run-wide settings (cache root)."""


def cell_dir(run_dir: Path, cell_id: str) -> Path:
    return Path(run_dir) / "cells" / cell_id


def is_done(run_dir: Path, cell_id: str) -> bool:
    return (cell_dir(run_dir, cell_id) / DONE).is_file()


def read_done(run_dir: Path, cell_id: str) -> dict[str, Any]:
    return json.loads((cell_dir(run_dir, cell_id) / DONE).read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- matrix -> cells
def agent_id(dataset: str, algo: str, srpl: bool, seed: int) -> str:
    return f"{dataset}-{algo}-{'srpl' if srpl else 'base'}-s{seed}"


def eval_id(agent: str, dataset: str, count: int, sigma: float) -> str:
    return f"eval-{agent}-on-{dataset}-n{count}-sigma{sigma:g}"


def matrix_cells(spec: MatrixSpec) -> list[Cell]:
    """Every cell of the matrix, dependencies before dependants; ids are unique."""
    cells: dict[str, Cell] = {}

    def add(cell: Cell) -> None:
        cells.setdefault(cell.cell_id, cell)

    for ds in spec.datasets:
        add(Cell(f"data-{ds.key}", "data", {"dataset": ds.key, "source": ds.source, "train_count": ds.train_count,
                                            "val_count": ds.val_count, "split_seed": spec.split_seed}))
    for ds in spec.datasets:
        add(Cell(f"eval-expert-on-{ds.key}-n{ds.val_count}-sigma0", "eval",
                 {"agent": "expert", "dataset": ds.key, "count": ds.val_count, "sigma": 0.0,
                  "seed": spec.eval_seed, "traffic": spec.traffic, **_rules(spec)},
                 (f"data-{ds.key}",)))
    rob = spec.datasets[0]
    if spec.stabilisation_sigmas:
        add(Cell(f"obs-{rob.key}", "obs", {"dataset": rob.key, "count": spec.stabilisation_observations,
                                           "seed": spec.eval_seed, "traffic": spec.traffic, **_rules(spec)},
                 (f"data-{rob.key}",)))
    for ds in spec.datasets:
        for algo in spec.algos:
            for srpl in spec.srpl:
                for seed in spec.seeds:
                    agent = agent_id(ds.key, algo, srpl, seed)
                    train = f"train-{agent}"
                    add(Cell(train, "train", {"dataset": ds.key, "algo": algo, "srpl": srpl, "seed": seed,
                                              "total_steps": spec.total_steps,
                                              "steps_per_epoch": spec.steps_per_epoch,
                                              "num_workers": spec.num_workers,
                                              "hidden_sizes": list(spec.hidden_sizes),
                                              "overrides": dict(spec.train_overrides), "traffic": spec.traffic,
                                              **_rules(spec)},
                             (f"data-{ds.key}",)))
                    targets = [d for d in spec.datasets if d.key == ds.key or spec.cross_dataset]
                    for target in targets:
                        add(_eval_cell(agent, train, target.key, target.val_count, 0.0, spec))
                    if ds.key == rob.key:
                        count = min(spec.robustness_scenarios, rob.val_count)
                        for sigma in spec.robustness_sigmas:
                            add(_eval_cell(agent, train, rob.key, count, sigma, spec))
                        if spec.stabilisation_sigmas:
                            add(Cell(f"stab-{agent}", "stab",
                                     {"agent": agent, "sigmas": list(spec.stabilisation_sigmas),
                                      "repeats": spec.stabilisation_repeats, "seed": spec.eval_seed},
                                     (train, f"obs-{rob.key}")))
    priority = {"data": 0, "train": 1, "obs": 2, "eval": 3, "stab": 4}
    return sorted(cells.values(), key=lambda c: priority[c.kind])  # stable: long training cells start first


def _rules(spec_or_params: MatrixSpec | Mapping[str, Any]) -> dict:
    """The task rules as a cell parameter / env argument, absent for the default (`paper`) so existing
    cells keep their parameters."""
    rules = spec_or_params.rules if isinstance(spec_or_params, MatrixSpec) else spec_or_params.get("rules", "paper")
    return {} if rules == "paper" else {"rules": rules}


def _eval_cell(agent: str, train: str, dataset: str, count: int, sigma: float, spec: MatrixSpec) -> Cell:
    return Cell(eval_id(agent, dataset, count, sigma), "eval",
                {"agent": agent, "train_cell": train, "dataset": dataset, "count": count, "sigma": sigma,
                 "seed": spec.eval_seed, "traffic": spec.traffic, **_rules(spec)}, (train, f"data-{dataset}"))


# ----------------------------------------------------------------------------- execution
def _one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".strip()
    return text.splitlines()[0] if text else type(exc).__name__


def run_cell(fn: CellFn, cell: Cell, run_dir: str, context: Mapping[str, Any]) -> dict[str, Any]:
    """Run one cell where a backend put it; never raises: failures come back as {'ok': False, 'error': ...}."""
    run_path = Path(run_dir)
    out = cell_dir(run_path, cell.cell_id)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        result = dict(fn(cell, run_path, out, context) or {})
    except Exception as exc:  # noqa: BLE001  (reported per cell; the batch goes on)
        atomic_write_text(out / ERROR, traceback.format_exc())
        return {"cell_id": cell.cell_id, "ok": False, "error": _one_line(exc),
                "wall_s": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    (out / ERROR).unlink(missing_ok=True)
    atomic_write_json(out / DONE, {"cell_id": cell.cell_id, "kind": cell.kind, "params": dict(cell.params),
                                   "result": result, "wall_s": round(wall, 3),
                                   "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    return {"cell_id": cell.cell_id, "ok": True, "result": result, "wall_s": wall}


def execute_cell(cell: Cell, run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    """The real cells: dispatch on kind."""
    import torch

    torch.set_num_threads(1)  # the same arithmetic in every backend, one core per cell
    kinds = {"data": _data_cell, "train": _train_cell, "eval": _eval_cell_run, "obs": _obs_cell,
             "stab": _stab_cell}
    if cell.kind not in kinds:
        raise ValueError(f"{cell.cell_id}: kind: unknown cell kind {cell.kind!r}")
    return kinds[cell.kind](cell.params, run_dir, out, context)


def _resolve(run_dir: Path, p: str) -> Path:
    q = Path(p)
    return q if q.is_absolute() else run_dir / q


def read_split(run_dir: Path, dataset: str) -> dict[str, Any]:
    """A data cell's split.json with paths resolved."""
    split = json.loads((cell_dir(run_dir, f"data-{dataset}") / "split.json").read_text(encoding="utf-8"))
    for part in ("train", "val"):
        split[part] = [str(_resolve(run_dir, p)) for p in split[part]]
    return split


def _cache_root(context: Mapping[str, Any]) -> str:
    return str(Path(context.get("cache_root", "sumo_nets")).resolve())


def _data_cell(p: Mapping[str, Any], run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    from srpl_sumo.utils.provenance import scenario_set_hash

    n_train, n_val = int(p["train_count"]), int(p["val_count"])
    if p["source"] == "synthetic":
        from srpl_sumo.scenario import generate_set, write_scenarionet

        scenarios = generate_set(SYNTHETIC_FLAVOURS[p["dataset"]], n_train + n_val, int(p["split_seed"]))
        files = []
        for i, sc in enumerate(scenarios):
            path = out / "scenarios" / f"{i:05d}.pkl"
            if not path.is_file():
                write_scenarionet(sc, path)
            files.append(path)
    else:
        from srpl_sumo.scenario import find_scenario_files

        source = Path(p["source"])
        if not source.exists():
            raise ValueError(f"{source}: --{p['dataset']}: no such file or folder")
        files = sorted(Path(f) for f in find_scenario_files(source))
        if not files:
            raise ValueError(f"{source}: --{p['dataset']}: no scenario files found")
    order = np.random.default_rng(int(p["split_seed"])).permutation(len(files))
    files = [files[i] for i in order]
    usable, failed = _convert_all(files, n_val + n_train, _cache_root(context), p["dataset"],
                                  bool(context.get("cell_progress")))
    val = usable[:n_val]
    train = usable[n_val:n_val + n_train]
    if not train or not val:
        raise ValueError(f"{p['source']}: {p['dataset']}: {len(usable)} usable scenarios, need at least 2 "
                         f"(failed: {len(failed)})")

    def rel(f: Path) -> str:
        try:
            return Path(f).resolve().relative_to(run_dir.resolve()).as_posix()
        except ValueError:
            return str(Path(f).resolve())

    split = {"dataset": p["dataset"], "train": [rel(f) for f in train], "val": [rel(f) for f in val],
             "failed": failed, "train_hash": scenario_set_hash(train), "val_hash": scenario_set_hash(val),
             "requested": {"train": n_train, "val": n_val}}
    atomic_write_text(out / "stats.csv", _dataset_stats(train + val, p["dataset"]).to_csv(index=True))
    atomic_write_json(out / "split.json", split)
    return {"train": len(train), "val": len(val), "failed": len(failed), "val_hash": split["val_hash"],
            "screened_out": sum(bool(x.get("screened_out")) for x in failed)}


def _convert_all(files: list[Path], needed: int, cache_root: str, dataset: str,
                 progress: bool) -> tuple[list[Path], list[dict[str, str]]]:
    """Convert scenarios in split order through the net cache until `needed` are usable (a large user
    dataset is not converted beyond what the split takes); a refused scenario is reported and dropped."""
    from tqdm import tqdm

    from srpl_sumo.net.screening import screen_kind, screen_scenario
    from srpl_sumo.scenario import load

    usable, failed = [], []
    with tqdm(total=min(needed, len(files)), desc=f"convert {dataset}", unit="scenario", leave=False,
              mininterval=2.0, disable=not progress) as bar:
        for f in files:
            if len(usable) >= needed:
                break
            try:
                reason = screen_scenario(load(f), cache_root)  # converts (cached); None: a driving task
            except Exception as exc:  # noqa: BLE001  (a scenario the converter refuses is listed, not fatal)
                failed.append({"path": str(f), "error": _one_line(exc)})
                continue
            if reason is not None:
                failed.append({"path": str(f), "error": reason, "screened_out": screen_kind(reason)})
                continue
            usable.append(f)
            bar.update(1)
    return usable, failed


def _dataset_stats(files: list[Path], dataset: str):
    from srpl_sumo.scenario import load, stats_table

    return stats_table({dataset: [load(f) for f in files]})


def _train_cell(p: Mapping[str, Any], run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    from srpl_sumo.algos import TrainConfig, train

    split = read_split(run_dir, p["dataset"])
    overrides = dict(p.get("overrides") or {})
    config = TrainConfig(algo=p["algo"], srpl=bool(p["srpl"]), seed=int(p["seed"]),
                         total_steps=int(p["total_steps"]), steps_per_epoch=int(p["steps_per_epoch"]),
                         num_workers=int(p["num_workers"]), hidden_sizes=tuple(p["hidden_sizes"]),
                         env_kwargs={"scenarios": split["train"], "traffic": p["traffic"], **_rules(p),
                                     "cache_root": _cache_root(context)},
                         **overrides)
    run = Path(train(config, out / "run", progress=bool(context.get("cell_progress", False))))
    final = run / "final.pt"
    if not final.is_file():
        raise RuntimeError(f"{run}: final.pt: training finished without a final checkpoint")
    return {"run_dir": run.relative_to(run_dir).as_posix(), "checkpoint": final.relative_to(run_dir).as_posix(),
            "progress": (run / "progress.csv").relative_to(run_dir).as_posix()}


def _load_agent(run_dir: Path, train_cell: str):
    from srpl_sumo.algos import load_policy

    return load_policy(_resolve(run_dir, read_done(run_dir, train_cell)["result"]["checkpoint"]))


def _eval_cell_run(p: Mapping[str, Any], run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    from srpl_sumo.evaluation.episodes import evaluate_policy
    from srpl_sumo.evaluation.summary import check_episodes

    split = read_split(run_dir, p["dataset"])
    scenarios = split["val"][: int(p["count"])]
    policy = "expert" if p["agent"] == "expert" else _load_agent(run_dir, p["train_cell"])
    from srpl_sumo.env.config import DrivingConfig

    n_videos = int(context.get("video_episodes", 2)) if float(p["sigma"]) == 0.0 else 0  # clips for the report
    df = evaluate_policy(policy, scenarios, traffic=p["traffic"], episodes=None, noise_sigma=float(p["sigma"]),
                         seed=int(p["seed"]), cache_root=_cache_root(context), config=DrivingConfig(**_rules(p)),
                         progress=bool(context.get("cell_progress", False)),
                         video_dir=out / "videos" if n_videos else None, video_episodes=n_videos)
    if "video" in df:  # paths relative to the run directory, as the report reads them
        df["video"] = [f"cells/{out.name}/videos/{v}" if isinstance(v, str) and v else "" for v in df["video"]]
    broken = df["scenario_id"].isna() | (df["scenario_id"].astype(str) == "") | df["reward"].isna()
    if broken.all():
        errors = df.get("simulation_error", pd.Series(["?"])).astype(str)
        raise RuntimeError(f"{out.name}: no episode could be run (first error: {errors.iloc[0]})")
    df = df[~broken].reset_index(drop=True)  # pairing by scenario_id drops the missing ones from the tests
    check_episodes(df, f"{out.name}/episodes.csv")
    atomic_write_text(out / "episodes.csv", df.to_csv(index=False))
    return {"episodes": len(df), "failed_episodes": int(broken.sum()), "val_hash": split["val_hash"]}


def _obs_cell(p: Mapping[str, Any], run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    """Observations along the Expert's (log-replay) drives through the validation scenarios, sampled evenly."""
    from srpl_sumo.env.driving_env import DrivingConfig, ScenarioDrivingEnv

    split = read_split(run_dir, p["dataset"])
    count = int(p["count"])
    env = ScenarioDrivingEnv(scenarios=split["val"], traffic=p["traffic"], sampling="sequential",
                             config=DrivingConfig(ego_control="log_replay", **_rules(p)),
                             cache_root=_cache_root(context))
    per_scenario: list[np.ndarray] = []
    try:
        for i in range(env.num_scenarios):
            obs, _ = env.reset(seed=int(p["seed"]) + i, options={"scenario_index": i})
            seen = [obs]
            done = False
            while not done:
                obs, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
                seen.append(obs)
                done = terminated or truncated
            per_scenario.append(np.stack(seen))
    finally:
        env.close()
    rng = np.random.default_rng(int(p["seed"]))
    take = np.array_split(np.arange(count), len(per_scenario))
    chosen = [rows[np.sort(rng.choice(len(rows), size=len(t), replace=len(rows) < len(t)))]
              for rows, t in zip(per_scenario, take) if len(t)]
    observations = np.concatenate(chosen).astype(np.float32)
    atomic_write_json(out / "observations.json", {"observations": observations.round(7).tolist()})
    return {"observations": len(observations)}


def read_observations(run_dir: Path, dataset: str) -> np.ndarray:
    data = json.loads((cell_dir(run_dir, f"obs-{dataset}") / "observations.json").read_text(encoding="utf-8"))
    return np.asarray(data["observations"], dtype=np.float32)


def _stab_cell(p: Mapping[str, Any], run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    from srpl_sumo.evaluation.analysis import action_stabilisation

    agent = p["agent"]
    dataset = agent.split("-", 1)[0]
    policy = _load_agent(run_dir, f"train-{agent}")
    obs = read_observations(run_dir, dataset)
    results = {}
    for sigma in p["sigmas"]:
        r = action_stabilisation(policy, obs, float(sigma), repeats=int(p["repeats"]), seed=int(p["seed"]))
        results[f"{float(sigma):g}"] = {"sigma": r.sigma, "clean": r.clean.round(7).tolist(),
                                        "noisy": r.noisy.round(7).tolist(),
                                        "deviation_var": r.deviation_var.tolist(), "total_var": r.total_var}
    atomic_write_json(out / "stabilisation.json", results)
    return {"sigmas": list(results)}


def describe_failure(run_dir: Path, cell_id: str) -> str:
    """Where a failed cell's traceback is kept (for the runner's one-line report)."""
    return os.fspath(cell_dir(run_dir, cell_id) / ERROR)
