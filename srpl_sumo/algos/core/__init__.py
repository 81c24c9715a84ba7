"""On-policy core shared by all learners: buffer + GAE, networks, normaliser, PPO/trust-region steps,
multipliers, rollout collection and the training loop (`core.trainer`, imported lazily by `srpl_sumo.algos`)."""

from .buffer import CriticBatch, RolloutBatch, RolloutBuffer, compute_gae, minibatches
from .learner import Learner
from .multipliers import Lagrange, PIDLagrange
from .networks import Critic, GaussianActor, mlp
from .normalize import IdentityNormalizer, RunningNormalizer
from .ppo_step import clipped_surrogate_loss, mean_kl, ppo_kl
from .rollout import Augmenter, Collector, RolloutPolicy, Segment, collect_segment, policy_input
from .trust_region import (
                           backtracking_line_search,
                           conjugate_gradient,
                           fisher_vector_product,
                           flat_grad,
                           flat_params,
                           set_flat_params,
)

__all__ = ["Augmenter", "Collector", "Critic", "CriticBatch", "GaussianActor", "IdentityNormalizer", "Lagrange",
           "Learner", "PIDLagrange", "RolloutBatch", "RolloutBuffer", "RolloutPolicy", "RunningNormalizer",
           "Segment", "backtracking_line_search", "clipped_surrogate_loss", "collect_segment", "compute_gae",
           "conjugate_gradient", "fisher_vector_product", "flat_grad", "flat_params", "mean_kl", "minibatches",
           "mlp", "policy_input", "ppo_kl", "set_flat_params"]
