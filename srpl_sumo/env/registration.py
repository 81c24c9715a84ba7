"""Gymnasium registration, run on `import srpl_sumo`."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "srpl_sumo/ScenarioDriving-v0"


def register_envs() -> None:
    """Register `srpl_sumo/ScenarioDriving-v0` (idempotent). The episode horizon is the env's own."""
    if ENV_ID in gym.registry:
        return
    gym.register(id=ENV_ID, entry_point="srpl_sumo.env.driving_env:ScenarioDrivingEnv")
