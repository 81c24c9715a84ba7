"""P3O (Zhang et al. 2022): penalised PPO, loss = PPO-clip(A_r) + kappa * ReLU(mean(rho A_c) + Jc - d).

The cost ratio is not clipped; Jc is this epoch's constraint estimate, a constant inside the ReLU.
"""

from __future__ import annotations

import torch

from .core.buffer import RolloutBatch
from .ppo import PPO


class P3O(PPO):
    name = "p3o"
    uses_cost = True

    def actor_loss(self, batch: RolloutBatch, idx: torch.Tensor, adv: torch.Tensor) -> torch.Tensor:
        reward_loss = super().actor_loss(batch, idx, adv)
        dist = self.actor(batch.obs[idx])
        ratio = torch.exp(self.actor.log_prob(dist, batch.act[idx]) - batch.logp[idx])
        surrogate_cost = (ratio * batch.adv_c[idx]).mean()
        return reward_loss + self.cfg.kappa * torch.relu(surrogate_cost + (self.jc - self.cost_limit))
