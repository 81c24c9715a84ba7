"""The Gymnasium env on SUMO: scenario driving task, reward/cost, wrappers, resilient vector env and workers."""

from .driving_env import DrivingConfig, ScenarioDrivingEnv
from .registration import ENV_ID, register_envs
from .reward import RewardConfig
from .vector import env_factory, make_vector_env
from .workers import EnvWorkers
from .wrappers import LidarNoise, SafetyGymWrapper

__all__ = ["DrivingConfig", "ENV_ID", "EnvWorkers", "env_factory", "LidarNoise", "RewardConfig", "SafetyGymWrapper", "ScenarioDrivingEnv",
           "make_vector_env", "register_envs"]
