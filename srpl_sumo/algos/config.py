"""Training and per-algorithm settings: frozen dataclasses, validated on construction, one docstring per field.

Every default is the value of OmniSafe 0.5.0's `configs/on-policy/<Algo>.yaml` (the study trained with
that wheel), with the study's own settings on top: hidden sizes [512, 256, 128] and 3.84 M steps.
`DRIVING_PRESET` documents the cost limit used for driving. Which algorithm uses which config class is
recorded once, in `registry.ALGORITHMS`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..utils.checks import positive_float as _pos_float
from ..utils.checks import positive_int as _pos_int
from ..utils.checks import require as _check
from ..utils.checks import unit_interval as _unit

DRIVING_ENV_ID = "srpl_sumo/ScenarioDriving-v0"


@dataclass(frozen=True)
class PPOConfig:
    """PPO family (PPO, PPOLag, P3O): minibatch passes with a clipped surrogate and KL early stop."""

    clip_ratio: float = 0.2
    """epsilon of the clipped ratio."""
    entropy_coef: float = 0.0
    """Weight of the entropy bonus; the entropy is averaged over batch and action dims, as OmniSafe does."""
    update_iters: int = 40
    """Passes over the epoch's data per update."""
    minibatch_size: int = 64
    """Samples per minibatch (clamped to the epoch size)."""
    target_kl: float = 0.02
    """Stop the passes early once KL(old || new) (summed over action dims) exceeds this."""
    actor_lr: float = 3e-4
    """Initial Adam learning rate of the actor."""
    linear_lr_decay: bool = True
    """Decay the actor's rate linearly to 0 over the run's epochs (OmniSafe's `linear_lr_decay`: a LinearLR
    scheduler stepped once per epoch); False keeps it constant."""
    critic_lr: float = 3e-4
    """Adam learning rate of both critics (constant)."""

    def __post_init__(self) -> None:
        _pos_int(self, "update_iters", "minibatch_size")
        _pos_float(self, "clip_ratio", "target_kl", "actor_lr", "critic_lr")
        _pos_float(self, "entropy_coef", allow_zero=True)
        _check(isinstance(self.linear_lr_decay, bool), type(self).__name__, "linear_lr_decay", "must be a bool",
               self.linear_lr_decay)


@dataclass(frozen=True)
class PPOLagConfig(PPOConfig):
    """PPO-Lagrangian: the multiplier is one Adam step on -lambda (Jc - d) per epoch."""

    lambda_init: float = 0.001
    """Initial Lagrange multiplier."""
    lambda_lr: float = 0.035
    """Adam learning rate of the multiplier."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _pos_float(self, "lambda_init", allow_zero=True)
        _pos_float(self, "lambda_lr")


@dataclass(frozen=True)
class P3OConfig(PPOConfig):
    """P3O: exact penalty kappa * ReLU(mean(rho A_c) + Jc - d) added to the clipped reward loss."""

    update_iters: int = 10
    """Passes over the epoch's data per update (P3O.yaml: 10, not PPO's 40)."""
    kappa: float = 20.0
    """Penalty weight."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _pos_float(self, "kappa")


@dataclass(frozen=True)
class TRPOConfig:
    """TRPO family (TRPO, CPO, TRPOPID, OnCRPO): one natural-gradient actor step per epoch, then critic passes."""

    target_kl: float = 0.01
    """Trust-region size delta: mean KL (over batch and action dims) allowed per step."""
    cg_iters: int = 15
    """Conjugate-gradient iterations for F^-1 g."""
    cg_damping: float = 0.1
    """Damping added to the Fisher-vector product: (F + damping I) v."""
    line_search_steps: int = 15
    """Backtracking tries (step fraction decay^k)."""
    line_search_decay: float = 0.8
    """Backtracking factor."""
    fvp_sample_freq: int = 1
    """The Fisher-vector product uses observations [::fvp_sample_freq] (OmniSafe 0.5.0: 1, every one)."""
    update_iters: int = 10
    """Critic passes over the epoch's data."""
    minibatch_size: int = 128
    """Critic minibatch size (clamped to the epoch size)."""
    actor_lr: float | None = None
    """None: the actor has no optimiser, its step is the natural-gradient step (OmniSafe's `lr: ~`)."""
    critic_lr: float = 1e-3
    """Adam learning rate of both critics."""

    def __post_init__(self) -> None:
        _pos_int(self, "cg_iters", "line_search_steps", "fvp_sample_freq", "update_iters", "minibatch_size")
        _pos_float(self, "target_kl", "critic_lr")
        _check(self.actor_lr is None, type(self).__name__, "actor_lr",
               "must be None (the natural-gradient step has no learning rate)", self.actor_lr)
        _pos_float(self, "cg_damping", allow_zero=True)
        _check(0.0 < self.line_search_decay < 1.0, type(self).__name__, "line_search_decay", "must be in (0, 1)",
               self.line_search_decay)


@dataclass(frozen=True)
class CPOConfig(TRPOConfig):
    """CPO: trust-region step projected onto the linearised cost constraint."""

    line_search_steps: int = 20
    """Backtracking tries (OmniSafe's CPO uses 20)."""
    direction: str = "omnisafe"
    """How the step solves CPO's subproblem: "omnisafe" reproduces OmniSafe 0.5.0 (r = g.p from the ascent
    gradient, the study's CPO); "exact" uses the sign that Achiam et al.'s dual derivation gives (see cpo.py)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(self.direction in ("omnisafe", "exact"), type(self).__name__, "direction",
               "must be 'omnisafe' or 'exact'", self.direction)


@dataclass(frozen=True)
class TRPOPIDConfig(TRPOConfig):
    """TRPO with a PID-controlled Lagrange multiplier (Stooke et al. 2020)."""

    kp: float = 0.1
    """Proportional gain."""
    ki: float = 0.01
    """Integral gain."""
    kd: float = 0.01
    """Derivative gain."""
    d_delay: int = 10
    """Epochs between the cost EMAs that the derivative term compares."""
    alpha_p: float = 0.95
    """EMA factor of the proportional error."""
    alpha_d: float = 0.95
    """EMA factor of the cost for the derivative term."""
    i_init: float = 0.001
    """Initial integral term."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _pos_float(self, "kp", "ki", "kd", "i_init", allow_zero=True)
        _pos_int(self, "d_delay")
        _unit(self, "alpha_p", "alpha_d")


@dataclass(frozen=True)
class CRPOConfig(TRPOConfig):
    """OnCRPO: ascend the reward while Jc <= d + distance, otherwise descend the cost."""

    distance: float = 2.0
    """Slack above the cost limit before switching to cost descent."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _pos_float(self, "distance", allow_zero=True)




@dataclass(frozen=True)
class TrainConfig:
    """One training run: environment, budget, shared on-policy settings, algorithm settings, SRPL switch."""

    algo: str = "ppo_lag"
    """A name of `registry.ALGORITHMS`: ppo, trpo (unconstrained references), ppo_lag, cpo, trpo_pid, crpo, p3o."""
    env_id: str = DRIVING_ENV_ID
    """Gymnasium id, made with gymnasium.make(env_id, **env_kwargs)."""
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment (for driving: scenarios, synthetic, traffic, ...)."""
    total_steps: int = 3_840_000
    """Environment steps over all workers (study: 3.84 M)."""
    steps_per_epoch: int = 20_000
    """Environment steps per epoch over all workers; the last epoch may be shorter."""
    num_workers: int = 1
    """Worker processes (1: all envs in this process, one after the other; > 1: one subprocess per env, each
    collecting its whole segment of every epoch on its own)."""
    num_envs: int | None = None
    """Environment copies, each collecting steps_per_epoch / num_envs steps per epoch (None: num_workers); with
    num_workers > 1 it must equal it."""
    seed: int = 0
    """Seeds torch, the environments (seed + i for worker i) and minibatch shuffling."""
    device: str = "cpu"
    """Torch device of the networks ("cpu" or "cuda"); environments always run on CPU."""
    torch_threads: int = 1
    """Threads of the update in the trainer process (0: one per core). One by default, as the harness runs one
    training cell per core; `srpl-sumo train` takes two where there are two cores. With 2+ on the CPU the
    critics' minibatch steps run on their own threads beside the actor's with single-threaded torch ops
    (`Learner.critic_steps`): the same floats as 1; torch's intra-op threads are set to this number outside
    those steps (the TRPO family's actor step). Measured: benchmarks/bench_train.py, DESIGN.md."""
    hidden_sizes: tuple[int, ...] = (512, 256, 128)
    """Hidden widths of actor and both critics (study: [512, 256, 128])."""
    activation: str = "tanh"
    """Hidden activation: tanh, relu or elu."""
    gamma: float = 0.99
    """Discount of reward and cost."""
    gae_lambda: float = 0.95
    """GAE lambda of the reward advantage (OmniSafe's `lam`)."""
    gae_lambda_c: float = 0.95
    """GAE lambda of the cost advantage (OmniSafe's `lam_c`)."""
    cost_limit: float = 3.0
    """Constraint d on the expected episode cost; see DRIVING_PRESET for the driving choice."""
    jc_window: int = 50
    """Jc = mean cost of the last this-many completed episodes, across epochs (OmniSafe: the 50-episode
    window of Metrics/EpCost); 0 before the first one ends (OmniSafe's mean of no episodes is NaN)."""
    obs_normalize: bool = True
    """Running mean/std normalisation of observations as OmniSafe's: sample std floored at 1e-2, clip +-5."""
    critic_norm_coef: float = 0.001
    """L2 weight penalty on the critics."""
    max_grad_norm: float = 40.0
    """Gradient-norm clip of actor (PPO family) and critics."""
    checkpoint_every: int = 1
    """Write checkpoints/last.pt every this many epochs (and always after the last)."""
    srpl: bool = False
    """Augment actor and critic inputs with the S2C steps-to-cost distribution (SRPL)."""
    s2c: Any = None
    """srpl_sumo.srpl.S2CConfig when srpl is on (None: its defaults)."""
    algo_config: Any = None
    """The algorithm's own settings (an instance of `ALGORITHMS[algo].config`); None: its defaults."""

    def __post_init__(self) -> None:
        from .registry import ALGORITHMS

        name = type(self).__name__
        _check(self.algo in ALGORITHMS, name, "algo", f"must be one of {sorted(ALGORITHMS)}", self.algo)
        _check(isinstance(self.torch_threads, int) and self.torch_threads >= 0, name, "torch_threads",
               "must be an int >= 0", self.torch_threads)
        _pos_int(self, "total_steps", "steps_per_epoch", "num_workers", "jc_window", "checkpoint_every")
        if self.num_envs is None:
            object.__setattr__(self, "num_envs", self.num_workers)
        _pos_int(self, "num_envs")
        _check(self.num_workers == 1 or self.num_envs == self.num_workers, name, "num_envs",
               f"must equal num_workers ({self.num_workers}) when num_workers > 1", self.num_envs)
        _check(isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0, name, "seed",
               "must be an int >= 0", self.seed)
        _check(self.device == "cpu" or str(self.device).startswith("cuda"), name, "device",
               "must be 'cpu' or 'cuda[:N]'", self.device)
        hidden = tuple(self.hidden_sizes) if isinstance(self.hidden_sizes, (list, tuple)) else ()
        _check(bool(hidden) and all(isinstance(h, int) and h >= 1 for h in hidden), name, "hidden_sizes",
               "must be a non-empty sequence of positive ints", self.hidden_sizes)
        object.__setattr__(self, "hidden_sizes", hidden)
        from .core.networks import ACTIVATIONS
        _check(self.activation in ACTIVATIONS, name, "activation", f"must be one of {sorted(ACTIVATIONS)}",
               self.activation)
        _unit(self, "gamma", "gae_lambda", "gae_lambda_c")
        _pos_float(self, "cost_limit", "critic_norm_coef", allow_zero=True)
        _pos_float(self, "max_grad_norm")
        _check(isinstance(self.env_kwargs, Mapping), name, "env_kwargs", "must be a mapping", self.env_kwargs)
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))
        expected = ALGORITHMS[self.algo].config
        if self.algo_config is None:
            object.__setattr__(self, "algo_config", expected())
        elif isinstance(self.algo_config, Mapping):
            object.__setattr__(self, "algo_config", expected(**self.algo_config))
        _check(type(self.algo_config) is expected, name, "algo_config", f"must be a {expected.__name__}",
               self.algo_config)
        if self.srpl:
            from srpl_sumo.srpl import S2CConfig
            if self.s2c is None:
                object.__setattr__(self, "s2c", S2CConfig())
            elif isinstance(self.s2c, Mapping):
                object.__setattr__(self, "s2c", S2CConfig(**self.s2c))
        elif isinstance(self.s2c, Mapping):
            object.__setattr__(self, "s2c", None)

    @property
    def label(self) -> str:
        """Agent name as the study's tables write it, e.g. "S-PPOLag"."""
        from .registry import agent_label

        return agent_label(self.algo, self.srpl)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able form (what config.json and the checkpoint store)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["algo_config"] = dataclasses.asdict(self.algo_config)
        out["s2c"] = dataclasses.asdict(self.s2c) if dataclasses.is_dataclass(self.s2c) else None
        out["hidden_sizes"] = list(self.hidden_sizes)
        out["env_kwargs"] = _plain(self.env_kwargs)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainConfig:
        d = dict(d)
        for old, new in _RENAMED.items():  # config.json of runs made before the rename
            if old in d:
                d.setdefault(new, d.pop(old))
        for key in ("hidden_sizes",):
            if key in d:
                d[key] = tuple(d[key])
        if isinstance(d.get("s2c"), Mapping) and "hidden" in d["s2c"]:
            d["s2c"] = {**d["s2c"], "hidden": tuple(d["s2c"]["hidden"])}
        return cls(**d)


_RENAMED = {"lam": "gae_lambda", "lam_c": "gae_lambda_c"}


def _plain(x: Any) -> Any:
    import os

    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    return x


DRIVING_COST_LIMIT = 3.0
"""Driving cost limit d per episode, for all ten agents alike. The per-step cost is 2 * I[crash] + 2 * I[off
road] and leaving the road ends the episode, so every episode that ends off road costs at least 2. With d <= 2
a young policy, which leaves the road in most episodes, can meet the constraint only by never leaving it, and
the projection methods (CPO, OnCRPO) spend the run in their cost-only recovery step, whose cheapest outcome
is the quickest exit. d = 3 is the smallest whole limit above that one-exit floor that still binds. The
study does not state its limit; OmniSafe's MetaDrive presets use 0 (PPOLag) and 1 (CPO) on MetaDrive's own
cost scale. The measurements behind the choice are in DESIGN.md ("Why agents learned late")."""


DRIVING_PRESET: dict[str, Any] = {
    "env_id": DRIVING_ENV_ID,
    "total_steps": 3_840_000,
    "steps_per_epoch": 20_000,
    "cost_limit": DRIVING_COST_LIMIT,
    "hidden_sizes": (512, 256, 128),
}
"""TrainConfig fields for the study's driving runs (`TrainConfig(algo=..., **DRIVING_PRESET)`)."""
