"""PPO-Lagrangian (Ray et al. 2019): PPO on (A_r - lambda A_c) / (1 + lambda), lambda by gradient ascent.

Once per epoch, before the policy update: one Adam step on -lambda (Jc - d), clamp lambda >= 0.
"""

from __future__ import annotations

import torch

from .core.multipliers import Lagrange, lagrangian_advantage
from .ppo import PPO


class PPOLag(PPO):
    name = "ppo_lag"
    uses_cost = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.lagrange = Lagrange(self.cost_limit, self.config.lambda_init, self.config.lambda_lr)

    def before_update(self, jc: float) -> dict[str, float]:
        return {"charts/lambda": self.lagrange.update(jc)}

    def surrogate_advantage(self, adv_r: torch.Tensor, adv_c: torch.Tensor, jc: float) -> torch.Tensor:
        return lagrangian_advantage(adv_r, adv_c, self.lagrange.value)

    def multiplier_state(self) -> dict:
        return {"lagrange": self.lagrange.state_dict()}

    def load_multiplier_state(self, state: dict) -> None:
        self.lagrange.load_state_dict(state["lagrange"])
