"""S2C settings: the study fixes the horizon, bin size and network; the training schedule is ours."""

from __future__ import annotations

from dataclasses import dataclass

from ..utils import checks

TRUNCATION_MODES = ("safe", "mask")
BUFFER_KINDS = ("history", "fifo")
BIN_WEIGHTS = ("history", "recent")
P_INPUTS = ("log", "raw")
S2C_INPUTS = ("normalized", "raw")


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
    buffer: str = "history"
    """Training buffer: "history" = the run's whole safety history (study: "the entire history of safety-relevant
    experiences"), one float16 reservoir per bin, sampled by each bin's share of all states ever seen (see
    `HistoryBuffer`); "fifo" = the newest `buffer_size` states in float32 (this project's first scheme)."""
    bin_capacity: int = 20_000
    """States kept per bin by the "history" buffer; below it every state of the run is kept."""
    bin_weights: str = "history"
    """How the "history" buffer draws a minibatch's bins: "history" = by each bin's share of every state the run
    produced (a buffer that kept them all); "recent" = by its share of the most recent states (label counts
    decayed by exp(-1 / recent_window) per state), so the label mix follows the current policy while the states
    inside each bin still come from the whole history."""
    recent_window: int = 100_000
    """Decay length, in labelled states, of the "recent" label counts (the "fifo" buffer's default span)."""
    buffer_size: int = 100_000
    """Capacity of the "fifo" buffer (oldest dropped first)."""
    updates_per_epoch: int = 100
    """Gradient steps per `update()` call, i.e. per training epoch of the learner."""
    target_update_period: int = 5
    """Copy the online S2C model into the target on the first trained round, then every this many trained rounds
    (the study: "periodically"); the policy sees the target."""
    p_input: str = "log"
    """How the target's distribution p enters actor and critics: "log" = clip(log p, -10, 0) / 5 + 1, in [-1, 1]
    (a confident model's small probabilities stay distinguishable); "raw" = p itself (the study's [s, p])."""
    s2c_input: str = "normalized"
    """What the S2C model reads: "normalized" = the very array the policy reads, the observation after the
    learner's normaliser (noise reaches both alike); "raw" = the env's observation."""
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
        checks.positive_int(self, "horizon", "bin_size", "batch_size", "buffer_size", "bin_capacity", "recent_window",
                            "updates_per_epoch", "target_update_period", "min_buffer_size", "heldout_size")
        checks.require(self.bin_size <= self.horizon, "S2CConfig", "bin_size", f"must be <= horizon ({self.horizon})",
                       self.bin_size)
        checks.positive_int(self, "heldout_every", minimum=2)
        object.__setattr__(self, "hidden", checks.positive_ints(self, "hidden"))
        checks.positive_float(self, "lr")
        checks.one_of(self, "buffer", BUFFER_KINDS)
        checks.one_of(self, "bin_weights", BIN_WEIGHTS)
        checks.one_of(self, "p_input", P_INPUTS)
        checks.one_of(self, "s2c_input", S2C_INPUTS)
        checks.one_of(self, "truncation", TRUNCATION_MODES)
        if self.buffer == "fifo":
            checks.require(self.min_buffer_size <= self.buffer_size, "S2CConfig", "min_buffer_size",
                           f"must be <= buffer_size ({self.buffer_size})", self.min_buffer_size)

    @property
    def n_bins(self) -> int:
        """Number of steps-to-cost classes, floor(H_s / b)."""
        return self.horizon // self.bin_size
