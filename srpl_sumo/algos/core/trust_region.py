"""Natural-gradient machinery: flat parameters, conjugate gradient, Fisher-vector product, line search."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch
from torch import nn
from torch.distributions import Normal

from .ppo_step import mean_kl


def flat_params(module: nn.Module) -> torch.Tensor:
    return torch.cat([p.data.reshape(-1) for p in module.parameters()])


def set_flat_params(module: nn.Module, flat: torch.Tensor) -> None:
    offset = 0
    for p in module.parameters():
        n = p.numel()
        p.data.copy_(flat[offset:offset + n].view_as(p))
        offset += n
    if offset != flat.numel():
        raise ValueError(f"flat vector has {flat.numel()} entries, module has {offset} parameters")


def flat_grad(output: torch.Tensor, params: Iterable[torch.Tensor], retain_graph: bool | None = None,
              create_graph: bool = False) -> torch.Tensor:
    params = list(params)
    grads = torch.autograd.grad(output, params, retain_graph=retain_graph, create_graph=create_graph,
                                allow_unused=True)
    return torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(grads, params)])


def conjugate_gradient(matvec: Callable[[torch.Tensor], torch.Tensor], b: torch.Tensor, iters: int = 15,
                       residual_tol: float = 1e-10, eps: float = 1e-6) -> torch.Tensor:
    """Approximate x = A^-1 b for symmetric positive-definite A given only v -> A v (no matrix formed).

    OmniSafe 0.5.0's iteration (utils/math.py), so that the natural-gradient steps agree: `eps` in both
    denominators, stop once |r| < residual_tol after an update.
    """
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = torch.dot(r, r)
    for _ in range(iters):
        ap = matvec(p)
        alpha = rr / (torch.dot(p, ap) + eps)
        x += alpha * p
        r -= alpha * ap
        rr_new = torch.dot(r, r)
        if torch.sqrt(rr_new) < residual_tol:
            break
        p = r + (rr_new / (rr + eps)) * p
        rr = rr_new
    return x


def fisher_vector_product(actor: nn.Module, obs: torch.Tensor, damping: float = 0.1
                          ) -> Callable[[torch.Tensor], torch.Tensor]:
    """v -> (H + damping I) v, H the Hessian of mean KL(pi_old || pi) at pi = pi_old (= the Fisher matrix)."""
    params = [p for p in actor.parameters() if p.requires_grad]

    def fvp(v: torch.Tensor) -> torch.Tensor:
        new = actor(obs)
        old = Normal(new.loc.detach(), new.scale.detach())
        grad_kl = flat_grad(mean_kl(old, new), params, create_graph=True)
        hv = flat_grad(torch.dot(grad_kl, v), params)
        return hv + damping * v

    return fvp


def backtracking_line_search(actor: nn.Module, step: torch.Tensor,
                             accept: Callable[[], tuple[bool | None, dict[str, float]]], max_steps: int = 15,
                             decay: float = 0.8) -> tuple[torch.Tensor, int, dict[str, float]]:
    """Try theta_old + decay^k step for k = 0..max_steps-1; `accept()` judges the actor as currently set.

    `accept()` returns True (take this step), False (try the next, shorter one) or None (give up: no step).
    Returns the accepted step (zeros if none), the 1-based accepted try (0 = none) and accept()'s
    diagnostics of the last try. The actor is left at theta_old; the caller applies the step.
    """
    theta_old = flat_params(actor)
    frac = 1.0
    info: dict[str, float] = {}
    try:
        for k in range(max_steps):
            set_flat_params(actor, theta_old + frac * step)
            ok, info = accept()
            if ok is None:
                break
            if ok:
                return frac * step, k + 1, info
            frac *= decay
        return torch.zeros_like(step), 0, info
    finally:
        set_flat_params(actor, theta_old)
