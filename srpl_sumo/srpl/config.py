"""S2C settings: the study fixes the horizon, bin size and network; the training schedule is ours."""

from __future__ import annotations

import math
from dataclasses import dataclass

TRUNCATION_MODES = ("safe", "mask")


def _positive_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"S2CConfig.{name}: must be a positive int, got {value!r}")


@dataclass(frozen=True)
class S2CConfig:
    """Steps-to-Cost model, its buffer and its update schedule (defaults follow the study where it says)."""

    horizon: int = 60
    """Safety horizon H_s in env steps: steps-to-cost is clipped here (study: 60)."""
    bin_size: int = 2
    """Env steps per bin b; the model predicts over floor(H_s / b) bins (study: 2 -> 30 bins)."""
    hidden: tuple[int, ...] = (256, 256, 128)
    """Hidden layer widths of the S2C MLP (study: [256, 256, 128])."""
    lr: float = 1e-3
    """Adam learning rate of the S2C model."""
    batch_size: int = 256
    """Minibatch size of one S2C gradient step, drawn uniformly from the buffer."""
    buffer_size: int = 100_000
    """Capacity of the FIFO buffer of labelled states (oldest dropped first)."""
    updates_per_epoch: int = 100
    """Gradient steps per `update()` call, i.e. per training epoch of the learner."""
    target_update_period: int = 5
    """Copy the online S2C model into the target every this many training rounds; the policy sees the target."""
    truncation: str = "safe"
    """Labels of truncated episodes: "safe" = no violation beyond the end (Algorithm 1 as written, as a
    reproduction did); "mask" = drop states whose label the observed steps cannot determine."""
    min_buffer_size: int = 1_000
    """No training until the buffer holds this many labelled states (avoids fitting the first episode)."""
    heldout_every: int = 10
    """Every this-many-th finished episode goes to the held-out buffer instead of the training buffer."""
    heldout_size: int = 10_000
    """Capacity of the FIFO held-out buffer used for the loss/accuracy/ECE diagnostics."""

    def __post_init__(self) -> None:
        for name in ("horizon", "bin_size", "batch_size", "buffer_size", "updates_per_epoch",
                     "target_update_period", "min_buffer_size", "heldout_size"):
            _positive_int(name, getattr(self, name))
        if self.bin_size > self.horizon:
            raise ValueError(f"S2CConfig.bin_size: must be <= horizon ({self.horizon}), got {self.bin_size}")
        if isinstance(self.heldout_every, bool) or not isinstance(self.heldout_every, int) or self.heldout_every < 2:
            raise ValueError(f"S2CConfig.heldout_every: must be an int >= 2, got {self.heldout_every!r}")
        hidden = tuple(self.hidden) if isinstance(self.hidden, (list, tuple)) else None
        if not hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden):
            raise ValueError(f"S2CConfig.hidden: must be a non-empty sequence of positive ints, got {self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)
        if not isinstance(self.lr, (int, float)) or isinstance(self.lr, bool) or not math.isfinite(self.lr) \
                or self.lr <= 0:
            raise ValueError(f"S2CConfig.lr: must be a finite float > 0, got {self.lr!r}")
        if self.truncation not in TRUNCATION_MODES:
            raise ValueError(f"S2CConfig.truncation: must be one of {TRUNCATION_MODES}, got {self.truncation!r}")
        if self.min_buffer_size > self.buffer_size:
            raise ValueError(f"S2CConfig.min_buffer_size: must be <= buffer_size ({self.buffer_size}), "
                             f"got {self.min_buffer_size}")

    @property
    def n_bins(self) -> int:
        """Number of steps-to-cost classes, floor(H_s / b)."""
        return self.horizon // self.bin_size
