"""OnCRPO (Xu et al. 2021), TRPO base: ascend A_r while Jc <= d + distance, otherwise descend A_c."""

from __future__ import annotations

import torch

from .trpo import TRPO


class CRPO(TRPO):
    name = "crpo"
    uses_cost = True

    def before_update(self, jc: float) -> dict[str, float]:
        return {"charts/crpo_cost_step": float(not self.reward_step(jc))}

    def reward_step(self, jc: float) -> bool:
        """True while the constraint holds within `distance`: the epoch's step ascends the reward."""
        return jc <= self.cost_limit + self.config.distance

    def surrogate_advantage(self, adv_r: torch.Tensor, adv_c: torch.Tensor, jc: float) -> torch.Tensor:
        return adv_r if self.reward_step(jc) else -adv_c
