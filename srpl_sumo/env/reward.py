"""Reward and cost terms of the study (PROTOCOL.md), as named terms so `info` can report each one.

Per step: reward = w_drive * progress_m - w_heading * |heading error| (rad) - w_lat * min(|lateral|, cap);
on the last step +success_reward on success, -failure_penalty on any other end (out of road, crash
when it terminates, time out). Cost = crash_cost * I[crash] + out_of_road_cost * I[out of road].
"""

from __future__ import annotations

from dataclasses import dataclass

from ..utils import checks


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward and cost terms (all defaults are the study's)."""

    w_drive: float = 1.0
    """Weight of the progress along the reference route (metres this step)."""
    w_heading: float = 1.0
    """Weight of the absolute heading error to the reference route (radians, in [0, pi])."""
    w_lateral: float = 1.0
    """Weight of the lateral distance to the reference path (metres, capped)."""
    lateral_cap_m: float = 2.0
    """The lateral penalty stops growing beyond this distance."""
    success_reward: float = 10.0
    """Terminal bonus on reaching the destination."""
    failure_penalty: float = 5.0
    """Terminal penalty on any other episode end (subtracted)."""
    crash_cost: float = 2.0
    """Cost of a step in which the ego overlaps any object."""
    out_of_road_cost: float = 2.0
    """Cost of a step in which the ego footprint leaves the drivable area."""

    def __post_init__(self) -> None:
        checks.positive_float(self, "w_drive", "w_heading", "w_lateral", "success_reward", "failure_penalty",
                              "crash_cost", "out_of_road_cost", allow_zero=True)
        checks.positive_float(self, "lateral_cap_m")


def reward_terms(config: RewardConfig, progress_m: float, heading_error_rad: float, lateral_m: float,
                 success: bool, failed: bool) -> dict[str, float]:
    """The named reward terms of one step (signed as they enter the sum)."""
    return {
        "reward_progress": config.w_drive * progress_m,
        "reward_heading": -config.w_heading * abs(heading_error_rad),
        "reward_lateral": -config.w_lateral * min(abs(lateral_m), config.lateral_cap_m),
        "reward_terminal": config.success_reward if success else (-config.failure_penalty if failed else 0.0),
    }


def step_cost(config: RewardConfig, crash: bool, out_of_road: bool) -> float:
    """Cost of one step: 2 x crash + 2 x out of the drivable area by default."""
    return config.crash_cost * float(crash) + config.out_of_road_cost * float(out_of_road)
