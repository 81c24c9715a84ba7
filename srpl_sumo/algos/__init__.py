"""Safe-RL learners on one on-policy core: CPO, PPOLag, TRPOPID, OnCRPO, P3O (+ PPO, TRPO references),
the training runner with the SRPL switch, and policy export for evaluation."""

from . import toy_env  # noqa: F401  (registers srpl_sumo/ToyHazard-v0)
from .config import (ALGO_CONFIGS, DRIVING_COST_LIMIT, DRIVING_PRESET, CPOConfig, CRPOConfig, P3OConfig, PPOConfig,
                     PPOLagConfig, TrainConfig, TRPOConfig, TRPOPIDConfig)
from .core.trainer import train
from .policy import Policy, load_policy
from .registry import ALGORITHMS, CONSTRAINED
from .toy_env import TOY_ENV_ID, ToyHazardEnv

__all__ = ["ALGORITHMS", "ALGO_CONFIGS", "CONSTRAINED", "DRIVING_COST_LIMIT", "DRIVING_PRESET", "TOY_ENV_ID",
           "CPOConfig", "CRPOConfig", "P3OConfig", "PPOConfig", "PPOLagConfig", "Policy", "TRPOConfig",
           "TRPOPIDConfig", "ToyHazardEnv", "TrainConfig", "load_policy", "train"]
