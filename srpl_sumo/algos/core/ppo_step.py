"""The PPO clipped surrogate and the KL used for its early stop."""

from __future__ import annotations

import torch
from torch.distributions import Normal, kl_divergence


def clipped_surrogate_loss(logp_new: torch.Tensor, logp_old: torch.Tensor, adv: torch.Tensor,
                           clip_ratio: float) -> torch.Tensor:
    """-mean(min(rho A, clip(rho, 1-eps, 1+eps) A)), rho = pi_new / pi_old."""
    ratio = torch.exp(logp_new - logp_old)
    clipped = torch.clamp(ratio, 1.0 - clip_ratio, 1.0 + clip_ratio)
    return -torch.min(ratio * adv, clipped * adv).mean()


def ppo_kl(old: Normal, new: Normal) -> float:
    """KL(old || new) summed over action dims, averaged over the batch (PPO's early-stop statistic)."""
    return float(kl_divergence(old, new).sum(-1).mean())


def mean_kl(old: Normal, new: Normal) -> torch.Tensor:
    """KL(old || new) averaged over batch and action dims (the trust-region constraint)."""
    return kl_divergence(old, new).mean()
