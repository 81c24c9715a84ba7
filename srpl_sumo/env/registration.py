"""Gymnasium registration, run on `import srpl_sumo`."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "srpl_sumo/ScenarioDriving-v0"
RULES = ("paper", "metadrive", "paper_clamped")
"""The env's task rule sets (`rules=`, `env/rules.py`): `paper`, the study's text; `metadrive`, MetaDrive 0.4.3
ScenarioEnv's rules with the study's weights; `paper_clamped`, the study's text with MetaDrive's
`no_negative_reward` clamp on the dense part of the step reward (progress, heading, lateral), the terminal
+10 / -5 added after it: a named option, not the protocol (DESIGN.md, "Why agents learned late")."""
TASK_NAMES = ("paper", "metadrive")
"""The task profiles' names (`env.config.TASKS`), for command-line parsers, which must not import the env (libsumo)."""


def register_envs() -> None:
    """Register `srpl_sumo/ScenarioDriving-v0` (idempotent). The episode horizon is the env's own."""
    if ENV_ID in gym.registry:
        return
    gym.register(id=ENV_ID, entry_point="srpl_sumo.env.driving_env:ScenarioDrivingEnv")
