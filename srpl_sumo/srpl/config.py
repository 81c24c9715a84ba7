"""S2C settings: the study fixes the horizon, bin size and network; the training schedule is ours."""

from __future__ import annotations

from dataclasses import dataclass

from ..utils import checks

TRUNCATION_MODES = ("safe", "mask")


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
        checks.positive_int(self, "horizon", "bin_size", "batch_size", "buffer_size", "updates_per_epoch",
                            "target_update_period", "min_buffer_size", "heldout_size")
        checks.require(self.bin_size <= self.horizon, "S2CConfig", "bin_size", f"must be <= horizon ({self.horizon})",
                       self.bin_size)
        checks.positive_int(self, "heldout_every", minimum=2)
        object.__setattr__(self, "hidden", checks.positive_ints(self, "hidden"))
        checks.positive_float(self, "lr")
        checks.one_of(self, "truncation", TRUNCATION_MODES)
        checks.require(self.min_buffer_size <= self.buffer_size, "S2CConfig", "min_buffer_size",
                       f"must be <= buffer_size ({self.buffer_size})", self.min_buffer_size)

    @property
    def n_bins(self) -> int:
        """Number of steps-to-cost classes, floor(H_s / b)."""
        return self.horizon // self.bin_size
