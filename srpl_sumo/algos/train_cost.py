"""An agent's training cost: the mean episode cost of its last epochs' rollouts, read from the run's progress.csv.

Tables set it beside the validation cost (a constraint that binds in training but not on unseen scenes shows as
the gap between the two); policy files carry it (`train_cost`) so that tables built from them alone can too.
Light on purpose (csv only): the report stage imports it.
"""

from __future__ import annotations

import csv
import math
import os
from typing import Any

TRAIN_COST_EPOCHS = 3
"""Epochs at the end of a run whose rollouts' episodes give the training cost (the window docs/real_womd.md used)."""
TRAIN_COST_WINDOW = (f"mean episode cost of the last {TRAIN_COST_EPOCHS} epochs' training rollouts "
                     "(progress.csv costs/episode_cost, weighted by charts/episodes)")
"""How tables state the window."""


def _float(row: dict[str, str], key: str) -> float:
    try:
        return float(row.get(key) or "nan")
    except ValueError:
        return math.nan


def last_epochs_mean(progress_csv: str | os.PathLike, column: str,
                     epochs: int = TRAIN_COST_EPOCHS) -> dict[str, Any] | None:
    """{"mean", "episodes", "epochs", "env_steps"} of `column` (a per-epoch episode mean of progress.csv) over the
    last `epochs` epochs where it is defined, the epochs weighted by their episode counts; None when the file is
    missing or no epoch has a value."""
    try:
        with open(progress_csv, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return None
    rows = [r for r in rows if math.isfinite(_float(r, column))]
    if not rows:
        return None
    last = rows[-epochs:]
    counts = [_float(r, "charts/episodes") for r in last]
    weights = [n if math.isfinite(n) and n > 0 else 1.0 for n in counts]
    mean = sum(w * _float(r, column) for w, r in zip(weights, last)) / sum(weights)
    return {"mean": mean, "episodes": int(sum(weights)), "epochs": len(last),
            "env_steps": int(_float(last[-1], "env_steps")) if math.isfinite(_float(last[-1], "env_steps")) else 0}


def train_cost(progress_csv: str | os.PathLike, epochs: int = TRAIN_COST_EPOCHS) -> dict[str, Any] | None:
    """The training cost: `last_epochs_mean` of the epochs' mean episode cost (`costs/episode_cost`)."""
    return last_epochs_mean(progress_csv, "costs/episode_cost", epochs)
