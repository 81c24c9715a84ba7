"""Evaluation: per-episode rollouts of a policy, summaries, paired Wilcoxon tests, robustness and stabilisation."""

from .analysis import action_stabilisation, add_lidar_noise, robustness_summary, stabilisation_comparison
from .episodes import evaluate_policy
from .stats import WilcoxonResult, cohen_label, paired_wilcoxon
from .summary import summarise_episodes

__all__ = [
    "WilcoxonResult",
    "action_stabilisation",
    "add_lidar_noise",
    "cohen_label",
    "evaluate_policy",
    "paired_wilcoxon",
    "robustness_summary",
    "stabilisation_comparison",
    "summarise_episodes",
]
