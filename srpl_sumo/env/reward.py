"""Reward and cost terms of the study (PROTOCOL.md), as named terms so `info` can report each one.

Per step: reward = w_drive * progress_m - w_heading * |heading error| (rad) - w_lat * min(|lateral|, cap);
on the last step +success_reward on success, -failure_penalty on any other end (out of road, crash
when it terminates, time out). Cost = crash_cost * I[crash] + out_of_road_cost * I[out of road].
`MetaDriveWeights` holds the same kind of weights for the `metadrive` rules (`rules.py` applies both).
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


@dataclass(frozen=True)
class MetaDriveWeights:
    """MetaDrive `SCENARIO_ENV_CONFIG` entries; the study's stated weights where it states them."""

    max_lateral_dist_m: float = 4.0
    """MetaDrive's default: out of road beyond it, and the lateral penalty's scale."""
    driving_reward: float = 1.0
    """The study's w_drive (MetaDrive's default is also 1)."""
    heading_penalty: float = 1.0
    """The study's w_heading."""
    lateral_penalty: float = 1.0
    """The study's w_lat (MetaDrive's default is 0.5)."""
    steering_range_penalty: float = 0.5
    """MetaDrive's default; the study does not name this term."""
    no_negative_reward: bool = True
    """The dense reward is clamped at 0 before any event replaces it."""
    crash_vehicle_penalty: float = 1.0
    crash_object_penalty: float = 1.0
    crash_human_penalty: float = 1.0
    on_lane_line_penalty: float = 1.0
    """Replaces the step reward while the footprint touches a solid line or road edge."""
    success_reward: float = 10.0
    """The study's +10 (MetaDrive's default is 5); replaces the step reward."""
    out_of_road_penalty: float = 5.0
    """The study's -5 (MetaDrive's default is also 5); replaces the step reward."""
    success_route_completion: float = 0.95
    """Success when route completion is strictly above this."""
    static_route_m: float = 2.0
    """A reference route shorter than this counts as arrived (MetaDrive: 'vehicle is static')."""
    relax_out_of_road_done: bool = True
    """MetaDrive's default: out of road is the lateral test; False: touching a continuous line is."""
    min_route_completion: float = -0.1
    """Out of road below this route completion (driving backwards off the start)."""

    def __post_init__(self) -> None:
        if not self.max_lateral_dist_m > 0:
            raise ValueError(f"max_lateral_dist_m: must be > 0, got {self.max_lateral_dist_m}")
