"""TRPO with a PID Lagrangian (Stooke et al. 2020): TRPO on (A_r - lambda A_c) / (1 + lambda),
lambda from a PID controller on Jc - d once per epoch (equations in `core.multipliers.PIDLagrange`)."""

from __future__ import annotations

import torch

from .core.multipliers import PIDLagrange, lagrangian_advantage
from .trpo import TRPO


class TRPOPID(TRPO):
    name = "trpo_pid"
    uses_cost = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        c = self.config
        self.pid = PIDLagrange(self.cost_limit, c.kp, c.ki, c.kd, c.d_delay, c.alpha_p, c.alpha_d, c.i_init)

    def before_update(self, jc: float) -> dict[str, float]:
        return {"charts/lambda": self.pid.update(jc)}

    def surrogate_advantage(self, adv_r: torch.Tensor, adv_c: torch.Tensor, jc: float) -> torch.Tensor:
        return lagrangian_advantage(adv_r, adv_c, self.pid.value)

    def multiplier_state(self) -> dict:
        return {"pid": self.pid.state_dict()}

    def load_multiplier_state(self, state: dict) -> None:
        self.pid.load_state_dict(state["pid"])
