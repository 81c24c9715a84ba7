"""Safe-RL learners on one on-policy core: CPO, PPOLag, TRPOPID, OnCRPO, P3O (+ PPO, TRPO references),
the training runner with the SRPL switch, and policy export for evaluation.

The configs, the algorithm registry and the toy env import without torch; the learners, the trainer and the
policy (torch) load when first used, so that building the command line does not import torch."""

from ..utils.lazy import lazy_exports
from . import toy_env  # noqa: F401  (registers srpl_sumo/ToyHazard-v0)
from .config import (DRIVING_COST_LIMIT, DRIVING_PRESET, CPOConfig, CRPOConfig, P3OConfig, PPOConfig, PPOLagConfig,
                     TrainConfig, TRPOConfig, TRPOPIDConfig)
from .registry import ALGORITHMS, CONSTRAINED, Algorithm, agent_label
from .toy_env import TOY_ENV_ID, ToyHazardEnv

_LAZY = {"train": ".core.trainer", "Policy": ".policy", "load_policy": ".policy"}
lazy_exports(__name__, _LAZY)

__all__ = ["ALGORITHMS", "CONSTRAINED", "DRIVING_COST_LIMIT", "DRIVING_PRESET", "TOY_ENV_ID", "Algorithm",
           "CPOConfig", "CRPOConfig", "P3OConfig", "PPOConfig", "PPOLagConfig", "Policy", "TRPOConfig",
           "TRPOPIDConfig", "ToyHazardEnv", "TrainConfig", "agent_label", "load_policy", "train"]
