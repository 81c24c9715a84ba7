"""A cell and where its files lie: `<run>/cells/<cell-id>/`, its `done.json` marker, the readers of what
finished cells wrote.

Below both `cells` (the matrix cut into cells, `run_cell`) and the cell kinds' work (`work`, `data_cell`),
so that those read in one direction: `cell_store` <- `work`, `data_cell` <- `cells`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from srpl_sumo.harness import ids
from srpl_sumo.harness.params import PARAMS_BY_KIND, CellParams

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

    @classmethod
    def of(cls, params: CellParams) -> Cell:
        """The cell of a kind's typed parameters (its id and deps follow from them)."""
        return cls(params.cell_id(), params.kind, params.to_params(), params.deps())

    def typed(self) -> CellParams:
        """`params` as this kind's dataclass."""
        return PARAMS_BY_KIND[self.kind].from_params(self.params)


def cell_dir(run_dir: Path, cell_id: str) -> Path:
    return Path(run_dir) / "cells" / cell_id


def is_done(run_dir: Path, cell_id: str) -> bool:
    return (cell_dir(run_dir, cell_id) / DONE).is_file()


def read_done(run_dir: Path, cell_id: str) -> dict[str, Any]:
    return json.loads((cell_dir(run_dir, cell_id) / DONE).read_text(encoding="utf-8"))


def _resolve(run_dir: Path, p: str) -> Path:
    q = Path(p)
    return q if q.is_absolute() else run_dir / q


def read_split(run_dir: Path, dataset: str) -> dict[str, Any]:
    """A data cell's split.json with paths resolved."""
    split = json.loads((cell_dir(run_dir, ids.data_id(dataset)) / "split.json").read_text(encoding="utf-8"))
    for part in ("train", "val"):
        split[part] = [str(_resolve(run_dir, p)) for p in split[part]]
    return split


def read_observations(run_dir: Path, dataset: str) -> np.ndarray:
    data = json.loads((cell_dir(run_dir, ids.obs_id(dataset)) / "observations.json").read_text(encoding="utf-8"))
    return np.asarray(data["observations"], dtype=np.float32)


def describe_failure(run_dir: Path, cell_id: str) -> str:
    """Where a failed cell's traceback is kept (for the runner's one-line report)."""
    return os.fspath(cell_dir(run_dir, cell_id) / ERROR)


def one_line(exc: BaseException) -> str:
    """The first line of an exception, with its type: what a batch reports per failed item."""
    text = f"{type(exc).__name__}: {exc}".strip()
    return text.splitlines()[0] if text else type(exc).__name__
