"""Steps-to-cost labels (the study's Algorithm 1), vectorised over the steps of one episode."""

from __future__ import annotations

import numpy as np

from .config import TRUNCATION_MODES

CENSORED = -1
"""Label of a state whose bin the observed steps cannot determine (truncation="mask")."""


def steps_to_cost_labels(costs: np.ndarray, horizon: int = 60, bin_size: int = 2, *, truncated: bool = False,
                         truncation: str = "safe") -> np.ndarray:
    """Bin of the steps until the next violation (c_t > 0) for every step of one episode.

    Algorithm 1: steps_t = 0 where c_t > 0, else min(next_violation_idx - t, H_s) with no later violation
    counting as H_s; bin_t = min(floor(steps_t / b), floor(H_s / b) - 1).

    An episode that ended by termination (``truncated=False``) is labelled exactly so. For a truncated
    episode the future after the last step is unknown:
    - ``truncation="safe"``: treat it as violation-free (the same as Algorithm 1 as written);
    - ``truncation="mask"``: a step with no observed violation at or after it is censored (label -1) when its
      true bin is not determined: its steps-to-cost is only known to be >= T - t, which fixes the bin only
      when T - t reaches the last bin, (floor(H_s / b) - 1) * b steps (always so when T - t >= H_s).
    """
    c = np.asarray(costs)
    if c.ndim != 1:
        raise ValueError(f"steps_to_cost_labels: costs must be 1-D (T,), got shape {c.shape}")
    if c.size and not np.all(np.isfinite(c)):
        raise ValueError("steps_to_cost_labels: costs contain NaN or inf")
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"steps_to_cost_labels: horizon must be a positive int, got {horizon!r}")
    if isinstance(bin_size, bool) or not isinstance(bin_size, (int, np.integer)) or not 1 <= bin_size <= horizon:
        raise ValueError(f"steps_to_cost_labels: bin_size must be an int in [1, horizon], got {bin_size!r}")
    if truncation not in TRUNCATION_MODES:
        raise ValueError(f"steps_to_cost_labels: truncation must be one of {TRUNCATION_MODES}, got {truncation!r}")
    n_steps = c.shape[0]
    n_bins = horizon // bin_size
    t = np.arange(n_steps, dtype=np.int64)
    no_violation = np.int64(n_steps + horizon)  # farther than any horizon: clips to H_s
    violation_idx = np.where(c > 0, t, no_violation)
    next_violation = np.minimum.accumulate(violation_idx[::-1])[::-1] if n_steps else violation_idx
    steps = np.minimum(next_violation - t, horizon)
    bins = np.minimum(steps // bin_size, n_bins - 1)
    if truncated and truncation == "mask":
        censored = (next_violation == no_violation) & (n_steps - t < (n_bins - 1) * bin_size)
        bins[censored] = CENSORED
    return bins
