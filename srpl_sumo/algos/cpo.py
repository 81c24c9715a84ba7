"""CPO (Achiam et al. 2017), TRPO base: the trust-region step projected onto the linearised cost constraint.

Subproblem, with g the reward-surrogate ascent gradient, b the cost-surrogate gradient, H the Fisher matrix,
c = Jc - d:  max_d g.d  s.t.  c + b.d <= 0,  d^T H d / 2 <= delta.  With x = H^-1 g, p = H^-1 b, q = g.x,
s = b.p, the Lagrangian g.d - nu (c + b.d) - lambda (d^T H d / 2 - delta) is maximised by
d = (x - nu p) / lambda, and the dual, to be maximised over lambda, nu >= 0, is
    -(q - 2 nu g.p + nu^2 s) / (2 lambda) - nu c - lambda delta,
whose nu-optimum is nu* = max(0, (lambda c + g.p) / s). Achiam et al. write it with r = g_loss^T H^-1 b,
g_loss = -g the gradient of the loss being minimised, i.e. r = -g.p:  nu* = max(0, (lambda c - r) / s),
lambda_mid = r / c and the dual f_a(lambda) = -(A / lambda + B lambda) / 2 - r c / s, A = q - r^2 / s,
B = 2 delta - c^2 / s. Cases: 4: |b|^2 <= 1e-6 and c < 0, 3: c < 0 and B < 0 (plain TRPO step);
2: c < 0 <= B, 1: c >= 0 and B >= 0 (the dual step); 0: infeasible, recovery step -sqrt(2 delta / s) p.

`CPOConfig.direction` picks the sign of r:
- "omnisafe" (default, the study's CPO): OmniSafe 0.5.0's cpo.py sets r = g.p with g the ASCENT gradient
  and then uses the formulas above, and it projects lambda with torch.clamp even when lambda_mid <= 0
  (the bounds cross and clamp returns the upper one, which can be negative). In case 1 this returns the
  plain TRPO step whenever lambda_b wins, which violates the linearised constraint, and the line search
  then usually finds no step; in case 2 with g.p > 0 lambda* can be negative and the step points downhill.
- "exact": r = -g.p as the derivation requires; lambda_mid <= 0 means the constraint does not bind
  on that side, so lambda* is lambda_b (c < 0) or lambda_a (c >= 0).
tests/algos/test_cpo.py checks both against hand values and the exact step against the brute-force optimum.

Line search (both directions, as OmniSafe): up to 20 tries; accept when the KL is within delta, the cost
surrogate rises by at most max(-c, 0) and, in cases 2-4, the reward surrogate does not fall. A try whose
loss cannot be evaluated (invalid distribution) is skipped; a non-finite KL ends the search without a step
(OmniSafe retries the same fraction, which fails the same way, until its tries run out).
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


def _clamp(v: float, low: float, high: float) -> float:
    """torch.clamp's rule: max with `low`, then min with `high` (so `high` wins when the bounds cross);
    NaN stays NaN."""
    return float(torch.clamp(torch.tensor(v, dtype=torch.float64), low, high))


def _dual_lambda(A: float, B: float, q: float, r: float, s: float, c: float, delta: float, direction: str) -> float:
    """lambda* of cases 1 and 2: the better of the two dual branches, each projected onto its side of r / c."""
    if direction == "exact":
        lam_a = math.sqrt(max(A / (B + 1e-8), 0.0))
    else:  # OmniSafe's torch.sqrt(A / B): inf or NaN at B = 0, NaN for A < 0 (CG error); NaN loses below
        ratio = A / B if B != 0 else (math.inf if A > 0 else math.nan)
        lam_a = math.sqrt(ratio) if ratio >= 0 else math.nan
    lam_b = math.sqrt(q / (2.0 * delta))
    lam_mid = r / (c + 1e-8)

    def f_a(lam: float) -> float:
        return -0.5 * (A / (lam + 1e-8) + B * lam) - r * c / (s + 1e-8)

    def f_b(lam: float) -> float:
        return -0.5 * (q / (lam + 1e-8) + 2.0 * delta * lam)

    if direction == "exact" and lam_mid <= 0:
        return lam_b if c < 0 else lam_a
    if c < 0:
        lam_a, lam_b = _clamp(lam_a, 0.0, lam_mid), _clamp(lam_b, lam_mid, math.inf)
    else:
        lam_a, lam_b = _clamp(lam_a, lam_mid, math.inf), _clamp(lam_b, 0.0, lam_mid)
    return lam_a if f_a(lam_a) >= f_b(lam_b) else lam_b


def cpo_direction(x: torch.Tensor, p: torch.Tensor, g: torch.Tensor, b: torch.Tensor, q: float, c: float,
                  target_kl: float, direction: str = "omnisafe") -> CPOStep:
    """Solve CPO's linear-quadratic subproblem in closed form (OmniSafe's 1e-8 guards); `direction` as in
    the module docstring. x = H^-1 g, p = H^-1 b, q = x.Hx, c = Jc - d."""
    g_dot_p = float(torch.dot(g, p))
    r = g_dot_p if direction == "omnisafe" else -g_dot_p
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
        lam_star = _dual_lambda(A, B, q, r, s, c, target_kl, direction)
        nu_star = max(lam_star * c - r, 0.0) / (s + 1e-8)
        return CPOStep((x - nu_star * p) / (lam_star + 1e-8), case, lam_star, nu_star)
    nu_star = math.sqrt(2.0 * target_kl / (s + 1e-8))
    return CPOStep(-nu_star * p, 0, 0.0, nu_star)


class CPO(TRPO):
    name = "cpo"
    uses_cost = True

    def actor_update(self, batch: RolloutBatch, jc: float) -> dict[str, float]:
        cfg = self.config
        params = list(self.actor.parameters())
        old = self.old_distribution(batch)
        fvp = self.fvp(batch)
        reward_loss = self.surrogate_loss(batch, batch.adv_r)
        reward_before = float(reward_loss.detach())
        g = -flat_grad(reward_loss, params)
        x = conjugate_gradient(fvp, g, cfg.cg_iters)
        q = float(torch.dot(x, fvp(x)))
        cost_loss = self.cost_surrogate(batch)
        cost_before = float(cost_loss.detach())
        b = flat_grad(cost_loss, params)
        p = conjugate_gradient(fvp, b, cfg.cg_iters)
        c = float(jc) - self.cost_limit
        sol = cpo_direction(x, p, g, b, q, c, cfg.target_kl, cfg.direction)

        def accept() -> tuple[bool | None, dict[str, float]]:
            with torch.no_grad():
                try:
                    new_reward = float(self.surrogate_loss(batch, batch.adv_r))
                except ValueError:  # the step made the distribution invalid (NaN parameters)
                    return False, {}
                new_cost = float(self.cost_surrogate(batch))
                kl = float(mean_kl(old, self.actor(batch.obs)))
            info = {"charts/kl": kl, "losses/actor": new_reward, "losses/cost_surrogate": new_cost}
            if not math.isfinite(kl):
                return None, info
            ok = (new_cost - cost_before <= max(-c, 0.0) and kl <= cfg.target_kl
                  and (sol.case <= 1 or reward_before - new_reward >= 0))
            return ok, info

        step, accepted, info = backtracking_line_search(self.actor, sol.direction, accept,
                                                        cfg.line_search_steps, cfg.line_search_decay)
        set_flat_params(self.actor, flat_params(self.actor) + step)
        info.update({"charts/cpo_case": float(sol.case), "charts/lambda": sol.lambda_star,
                     "charts/nu": sol.nu_star, "charts/line_search_step": float(accepted),
                     "losses/actor_before": reward_before})
        return info
