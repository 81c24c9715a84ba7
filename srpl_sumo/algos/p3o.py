"""P3O (Zhang et al. 2022): penalised PPO, loss = PPO-clip(A_r) + kappa * ReLU(mean(rho A_c) + Jc - d).

The cost ratio is not clipped; Jc is this epoch's constraint estimate, a constant inside the ReLU. OmniSafe's
P3O.yaml runs 10 passes per epoch (not PPO's 40) and decays the actor's rate linearly to 0.
"""

from __future__ import annotations

import torch

from .core.buffer import RolloutBatch
from .ppo import PPO


class P3O(PPO):
    name = "p3o"
    uses_cost = True

    def actor_loss(self, batch: RolloutBatch, idx: torch.Tensor, adv: torch.Tensor, jc: float) -> torch.Tensor:
        reward_loss = super().actor_loss(batch, idx, adv, jc)
        dist = self.actor(batch.obs[idx])
        ratio = torch.exp(self.actor.log_prob(dist, batch.act[idx]) - batch.logp[idx])
        surrogate_cost = (ratio * batch.adv_c[idx]).mean()
        return reward_loss + self.config.kappa * torch.relu(surrogate_cost + (jc - self.cost_limit))
