"""SRPL: Steps-to-Cost labels, the S2C model and its buffer, and the observation augmentation."""

from .augmenter import SRPLAugmenter
from .buffer import HistoryBuffer, LabelBuffer
from .config import S2CConfig
from .diagnostics import (
    expected_calibration_error,
    majority_margin_p,
    plot_episode_prediction,
    top1_accuracy,
    violation_auroc,
)
from .labels import CENSORED, steps_to_cost_labels
from .model import S2CModel

__all__ = ["CENSORED", "HistoryBuffer", "LabelBuffer", "S2CConfig", "S2CModel", "SRPLAugmenter", "expected_calibration_error",
           "majority_margin_p", "plot_episode_prediction", "steps_to_cost_labels", "top1_accuracy", "violation_auroc"]
