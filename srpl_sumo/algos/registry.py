"""Algorithm name -> learner class (configs are in `config.ALGO_CONFIGS`)."""

from __future__ import annotations

from .core.learner import Learner
from .cpo import CPO
from .crpo import CRPO
from .p3o import P3O
from .ppo import PPO
from .ppo_lag import PPOLag
from .trpo import TRPO
from .trpo_pid import TRPOPID

ALGORITHMS: dict[str, type[Learner]] = {
    "ppo": PPO, "trpo": TRPO,
    "ppo_lag": PPOLag, "cpo": CPO, "trpo_pid": TRPOPID, "crpo": CRPO, "p3o": P3O,
}
"""The study's five constrained learners plus the unconstrained PPO and TRPO references."""

CONSTRAINED = ("cpo", "ppo_lag", "trpo_pid", "crpo", "p3o")
"""The five algorithms of the study, in its table order."""
