"""The Gymnasium env on SUMO: scenario driving task, reward/cost, wrappers, resilient vector env and workers.

Names load on first use: `import srpl_sumo` registers the env id (gymnasium only) without importing libsumo."""

from ..utils.lazy import lazy_exports
from .registration import ENV_ID, register_envs

_LAZY = {"DrivingConfig": ".driving_env", "ScenarioDrivingEnv": ".driving_env", "RewardConfig": ".reward",
         "env_factory": ".vector", "make_vector_env": ".vector", "EnvWorkers": ".workers",
         "LidarNoise": ".wrappers", "SafetyGymWrapper": ".wrappers"}
lazy_exports(__name__, _LAZY)

__all__ = ["DrivingConfig", "ENV_ID", "EnvWorkers", "env_factory", "LidarNoise", "RewardConfig", "SafetyGymWrapper", "ScenarioDrivingEnv",
           "make_vector_env", "register_envs"]
