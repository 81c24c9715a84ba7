"""TRPO (Schulman et al. 2015): the base of CPO, TRPOPID and OnCRPO.

Per epoch: one natural-gradient actor step on the full batch, x = CG(F, g), step sqrt(2 delta / x^T F x) x,
backtracking line search (accept if the surrogate improves and mean KL <= delta, else no step); then
`update_iters` passes of critic minibatches.
"""

from __future__ import annotations

import math

import torch
from torch.distributions import Normal

from .core.buffer import RolloutBatch
from .core.learner import Learner
from .core.ppo_step import mean_kl
from .core.trust_region import (
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    set_flat_params,
)


class TRPO(Learner):
    """Unconstrained TRPO; the cost critic is not trained."""

    name = "trpo"
    uses_cost = False

    def surrogate_loss(self, batch: RolloutBatch, adv: torch.Tensor) -> torch.Tensor:
        """-mean(rho A): the importance-weighted surrogate to minimise (no clipping, no entropy)."""
        dist = self.actor(batch.obs)
        ratio = torch.exp(self.actor.log_prob(dist, batch.act) - batch.logp)
        return -(ratio * adv).mean()

    def cost_surrogate(self, batch: RolloutBatch) -> torch.Tensor:
        """mean(rho A_c): first-order change of the expected cost."""
        dist = self.actor(batch.obs)
        ratio = torch.exp(self.actor.log_prob(dist, batch.act) - batch.logp)
        return (ratio * batch.adv_c).mean()

    def old_distribution(self, batch: RolloutBatch) -> Normal:
        with torch.no_grad():
            d = self.actor(batch.obs)
        return Normal(d.loc.clone(), d.scale.clone())

    def fvp(self, batch: RolloutBatch):
        return fisher_vector_product(self.actor, batch.obs[::self.config.fvp_sample_freq], self.config.cg_damping)

    def actor_update(self, batch: RolloutBatch, jc: float) -> dict[str, float]:
        adv = self.surrogate_advantage(batch.adv_r, batch.adv_c, jc).detach()
        params = list(self.actor.parameters())
        old = self.old_distribution(batch)
        loss = self.surrogate_loss(batch, adv)
        loss_before = float(loss.detach())
        g = -flat_grad(loss, params)
        fvp = self.fvp(batch)
        x = conjugate_gradient(fvp, g, self.config.cg_iters)
        xfx = torch.dot(x, fvp(x))
        step = torch.sqrt(2.0 * self.config.target_kl / (xfx + 1e-8)) * x

        def accept() -> tuple[bool, dict[str, float]]:
            with torch.no_grad():
                new_loss = float(self.surrogate_loss(batch, adv))
                kl = float(mean_kl(old, self.actor(batch.obs)))
            ok = math.isfinite(new_loss) and loss_before - new_loss >= 0 and kl <= self.config.target_kl
            return ok, {"charts/kl": kl, "losses/actor": new_loss}

        step, accepted, info = backtracking_line_search(self.actor, step, accept, self.config.line_search_steps,
                                                        self.config.line_search_decay)
        set_flat_params(self.actor, flat_params(self.actor) + step)
        info.update({"charts/line_search_step": float(accepted), "losses/actor_before": loss_before})
        return info

    def update(self, batch: RolloutBatch, jc: float) -> dict[str, float]:
        info = self.before_update(jc)
        info.update(self.actor_update(batch, jc))
        info.update(self.fit_critics(batch, self.config.update_iters,
                                     min(self.config.minibatch_size, batch.obs.shape[0])))
        return info
