"""Safe-RL learners on one on-policy core: CPO, PPOLag, TRPOPID, OnCRPO, P3O (+ PPO, TRPO references),
the training runner with the SRPL switch, and policy export for evaluation.

The configs, the algorithm registry and the toy env import without torch; the runner and the policy are
imported on first use (PEP 562), so that stages reading only the registry (report, harness) stay light.
"""

from __future__ import annotations

import importlib
from typing import Any

from .config import (
    DRIVING_COST_LIMIT,
    DRIVING_PRESET,
    CPOConfig,
    CRPOConfig,
    P3OConfig,
    PPOConfig,
    PPOLagConfig,
    TrainConfig,
    TRPOConfig,
    TRPOPIDConfig,
)
from .registry import ALGORITHMS, CONSTRAINED, Algorithm, agent_label
from .toy_env import TOY_ENV_ID, ToyHazardEnv  # registers srpl_sumo/ToyHazard-v0

_LAZY = {"train": ".core.trainer", "Policy": ".policy", "load_policy": ".policy"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ALGORITHMS", "CONSTRAINED", "DRIVING_COST_LIMIT", "DRIVING_PRESET", "TOY_ENV_ID", "Algorithm",
           "CPOConfig", "CRPOConfig", "P3OConfig", "PPOConfig", "PPOLagConfig", "Policy", "TRPOConfig",
           "TRPOPIDConfig", "ToyHazardEnv", "TrainConfig", "agent_label", "load_policy", "train"]
