"""CPO (Achiam et al. 2017), TRPO base: the trust-region step projected onto the linearised cost constraint.

With g the reward-surrogate (ascent) gradient, b the cost-surrogate gradient, x = F^-1 g, p = F^-1 b,
q = x^T F x, r = -g.p (Achiam's r = g_loss^T F^-1 b, g_loss = -g the gradient of the loss being minimised),
s = b.p, c = Jc - d, A = q - r^2/s, B = 2 delta - c^2/s, the cases are
4: |b|^2 <= 1e-6 and c < 0 (constraint irrelevant), 3: c < 0 and B < 0 (trust region inside the safe set):
plain TRPO step; 2: c < 0 and B >= 0, 1: c >= 0 and B >= 0: the dual solution
step = (x - nu* p) / lambda*, nu* = max(0, lambda* c - r) / s; 0: infeasible: recovery step
-sqrt(2 delta / s) p (pure cost descent).

Sign note: OmniSafe's cpo.py forms r from the ascent gradient (r = g.p) and then uses Achiam's formulas, which
were derived for the loss gradient; that flips r and, in case 1, returns a step that violates the linearised
constraint. We keep Achiam's convention (tests/algos/test_core.py checks the case-1 step against brute force).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .core.buffer import RolloutBatch
from .core.ppo_step import mean_kl
from .core.trust_region import backtracking_line_search, conjugate_gradient, flat_grad, flat_params, set_flat_params
from .trpo import TRPO


class CPOStep(NamedTuple):
    direction: torch.Tensor
    case: int
    lambda_star: float
    nu_star: float


def cpo_case(b_norm_sq: float, c: float, B: float) -> int:
    """CPO's optimisation case (see module docstring)."""
    if b_norm_sq <= 1e-6 and c < 0:
        return 4
    if c < 0 and B < 0:
        return 3
    if c < 0 <= B:
        return 2
    if c >= 0 and B >= 0:
        return 1
    return 0


def cpo_direction(x: torch.Tensor, p: torch.Tensor, g: torch.Tensor, b: torch.Tensor, q: float, c: float,
                  target_kl: float) -> CPOStep:
    """Solve CPO's linear-quadratic subproblem in closed form (Achiam et al.'s dual, OmniSafe's 1e-8 guards)."""
    r = -float(torch.dot(g, p))
    s = float(torch.dot(b, p))
    b_norm_sq = float(torch.dot(b, b))
    if b_norm_sq <= 1e-6 and c < 0:
        A = B = 0.0
    else:
        A = q - r ** 2 / (s + 1e-8)
        B = 2.0 * target_kl - c ** 2 / (s + 1e-8)
    case = cpo_case(b_norm_sq, c, B)
    if case in (3, 4):
        alpha = math.sqrt(2.0 * target_kl / (q + 1e-8))
        return CPOStep(alpha * x, case, 1.0 / (alpha + 1e-8), 0.0)
    if case in (1, 2):
        lam_a = math.sqrt(max(A / (B + 1e-8), 0.0))
        lam_b = math.sqrt(q / (2.0 * target_kl))
        lam_mid = r / (c + 1e-8)

        def f_a(lam: float) -> float:
            return -0.5 * (A / (lam + 1e-8) + B * lam) - r * c / (s + 1e-8)

        def f_b(lam: float) -> float:
            return -0.5 * (q / (lam + 1e-8) + 2.0 * target_kl * lam)

        if lam_mid > 0:  # project each candidate onto its side of lambda = r / c
            if c < 0:
                lam_a, lam_b = min(lam_a, lam_mid), max(lam_b, lam_mid)
            else:
                lam_a, lam_b = max(lam_a, lam_mid), min(lam_b, lam_mid)
            lam_star = lam_a if f_a(lam_a) >= f_b(lam_b) else lam_b
        else:
            lam_star = lam_b if c < 0 else lam_a
        nu_star = max(lam_star * c - r, 0.0) / (s + 1e-8)
        return CPOStep((x - nu_star * p) / (lam_star + 1e-8), case, lam_star, nu_star)
    nu_star = math.sqrt(2.0 * target_kl / (s + 1e-8))
    return CPOStep(-nu_star * p, 0, 0.0, nu_star)


class CPO(TRPO):
    name = "cpo"
    uses_cost = True

    def actor_update(self, batch: RolloutBatch) -> dict[str, float]:
        params = list(self.actor.parameters())
        old = self.old_distribution(batch)
        fvp = self.fvp(batch)
        reward_loss = self.surrogate_loss(batch, batch.adv_r)
        reward_before = float(reward_loss.detach())
        g = -flat_grad(reward_loss, params)
        x = conjugate_gradient(fvp, g, self.cfg.cg_iters)
        q = float(torch.dot(x, fvp(x)))
        cost_loss = self.cost_surrogate(batch)
        cost_before = float(cost_loss.detach())
        b = flat_grad(cost_loss, params)
        p = conjugate_gradient(fvp, b, self.cfg.cg_iters)
        c = self.jc - self.cost_limit
        sol = cpo_direction(x, p, g, b, q, c, self.cfg.target_kl)

        def accept() -> tuple[bool, dict[str, float]]:
            with torch.no_grad():
                new_reward = float(self.surrogate_loss(batch, batch.adv_r))
                new_cost = float(self.cost_surrogate(batch))
                kl = float(mean_kl(old, self.actor(batch.obs)))
            finite = math.isfinite(new_reward) and math.isfinite(new_cost)
            ok = (finite and new_cost - cost_before <= max(-c, 0.0) and kl <= self.cfg.target_kl
                  and (sol.case <= 1 or reward_before - new_reward >= 0))
            return ok, {"charts/kl": kl, "losses/actor": new_reward, "losses/cost_surrogate": new_cost}

        step, accepted, info = backtracking_line_search(self.actor, sol.direction, accept,
                                                        self.cfg.line_search_steps, self.cfg.line_search_decay)
        set_flat_params(self.actor, flat_params(self.actor) + step)
        info.update({"charts/cpo_case": float(sol.case), "charts/lambda": sol.lambda_star,
                     "charts/nu": sol.nu_star, "charts/line_search_step": float(accepted),
                     "losses/actor_before": reward_before})
        return info
