"""The data cell: a dataset's deterministic train/validation split, its conversion, its statistics."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from srpl_sumo.harness.cells import _one_line
from srpl_sumo.harness.params import DataParams
from srpl_sumo.harness.spec import SYNTHETIC_FLAVOURS
from srpl_sumo.utils.io import atomic_write_json, atomic_write_text


def cache_root(context: Mapping[str, Any]) -> str:
    """The conversion cache of the node the cell runs on."""
    return str(Path(context.get("cache_root", "sumo_nets")).resolve())


def _source_files(p: DataParams, out: Path) -> list[Path]:
    if p.source == "synthetic":
        from srpl_sumo.scenario import generate_set, write_scenarionet

        scenarios = generate_set(SYNTHETIC_FLAVOURS[p.dataset], p.train_count + p.val_count, int(p.split_seed))
        files = []
        for i, sc in enumerate(scenarios):
            path = out / "scenarios" / f"{i:05d}.pkl"
            if not path.is_file():
                write_scenarionet(sc, path)
            files.append(path)
        return files
    from srpl_sumo.scenario import find_scenario_files

    source = Path(p.source)
    if not source.exists():
        raise ValueError(f"{source}: --{p.dataset}: no such file or folder")
    files = sorted(Path(f) for f in find_scenario_files(source))
    if not files:
        raise ValueError(f"{source}: --{p.dataset}: no scenario files found")
    return files


def data_cell(p: DataParams, run_dir: Path, out: Path, context: Mapping[str, Any]) -> dict[str, Any]:
    from srpl_sumo.utils.provenance import scenario_set_hash

    n_train, n_val = int(p.train_count), int(p.val_count)
    files = _source_files(p, out)
    order = np.random.default_rng(int(p.split_seed)).permutation(len(files))
    files = [files[i] for i in order]
    usable, failed = _convert_all(files, n_val + n_train, cache_root(context), p.dataset,
                                  bool(context.get("cell_progress")))
    val = usable[:n_val]
    train = usable[n_val:n_val + n_train]
    if not train or not val:
        raise ValueError(f"{p.source}: {p.dataset}: {len(usable)} usable scenarios, need at least 2 "
                         f"(failed: {len(failed)})")

    def rel(f: Path) -> str:
        try:
            return Path(f).resolve().relative_to(run_dir.resolve()).as_posix()
        except ValueError:
            return str(Path(f).resolve())

    split = {"dataset": p.dataset, "train": [rel(f) for f in train], "val": [rel(f) for f in val],
             "failed": failed, "train_hash": scenario_set_hash(train), "val_hash": scenario_set_hash(val),
             "requested": {"train": n_train, "val": n_val}}
    atomic_write_text(out / "stats.csv", _dataset_stats(train + val, p.dataset).to_csv(index=True))
    atomic_write_json(out / "split.json", split)
    return {"train": len(train), "val": len(val), "failed": len(failed), "val_hash": split["val_hash"]}


def _convert_all(files: list[Path], needed: int, cache: str, dataset: str,
                 progress: bool) -> tuple[list[Path], list[dict[str, str]]]:
    """Convert scenarios in split order through the net cache until `needed` are usable (a large user
    dataset is not converted beyond what the split takes); a refused scenario is reported and dropped."""
    from tqdm import tqdm

    from srpl_sumo.net import convert
    from srpl_sumo.scenario import load

    usable, failed = [], []
    with tqdm(total=min(needed, len(files)), desc=f"convert {dataset}", unit="scenario", leave=False,
              mininterval=2.0, disable=not progress) as bar:
        for f in files:
            if len(usable) >= needed:
                break
            try:
                convert(load(f), Path(cache))
            except Exception as exc:  # noqa: BLE001  (a scenario the converter refuses is listed, not fatal)
                failed.append({"path": str(f), "error": _one_line(exc)})
                continue
            usable.append(f)
            bar.update(1)
    return usable, failed


def _dataset_stats(files: list[Path], dataset: str):
    from srpl_sumo.scenario import load, stats_table

    return stats_table({dataset: [load(f) for f in files]})
