"""The controlled ego: a kinematic bicycle model driven by normalised [acceleration, steering] actions.

The reference point is the box centre (as in the logs); the slip angle at the centre follows from the
steering angle and the centre's distance to the rear axle (half the wheelbase). No world is needed,
so the dynamics are testable alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..utils import checks


@dataclass(frozen=True)
class EgoParams:
    """Physical limits of the ego; actions in [-1, 1] are scaled to them."""

    length_m: float = 4.5
    """Footprint length (from the logged ego where known)."""
    width_m: float = 1.9
    """Footprint width (from the logged ego where known)."""
    wheelbase_m: float = 2.7
    """Distance between the axles; the centre sits half of it ahead of the rear axle."""
    max_accel_mps2: float = 3.0
    """Acceleration at action +1."""
    max_brake_mps2: float = 6.0
    """Deceleration at action -1."""
    max_steer_rad: float = math.radians(40.0)
    """Front-wheel angle at action +-1 (positive steers left)."""
    max_speed_mps: float = 30.0
    """Speed cap, also the scale of the speed observation."""
    dt_s: float = 0.1
    """Integration step (the log rate)."""

    def __post_init__(self) -> None:
        checks.positive_float(self, "length_m", "width_m", "wheelbase_m", "max_accel_mps2", "max_brake_mps2",
                              "max_speed_mps", "dt_s")
        checks.require(0 < self.max_steer_rad < math.pi / 2, "EgoParams", "max_steer_rad", "must be in (0, pi/2)",
                       self.max_steer_rad)

    def sized(self, length_m: float, width_m: float) -> "EgoParams":
        """These limits with the logged ego's footprint (wheelbase 60 % of the length, as on cars).

        The longer side is taken as the length: some logs (nuScenes via ScenarioNet) swap the two.
        """
        if not (length_m > 0.5 and width_m > 0.3):
            return self
        length_m, width_m = max(length_m, width_m), min(length_m, width_m)
        return replace(self, length_m=float(length_m), width_m=float(width_m), wheelbase_m=0.6 * float(length_m))


@dataclass
class EgoState:
    x: float
    y: float
    heading: float
    speed_mps: float
    steer_rad: float = 0.0


class BicycleModel:
    """Kinematic bicycle: steering is set directly (no actuator lag), acceleration integrates speed."""

    def __init__(self, params: EgoParams, state: EgoState) -> None:
        self.params = params
        self.state = state

    def step(self, action: np.ndarray) -> EgoState:
        """Advance one `dt_s` with action [acceleration, steering] in [-1, 1] (clipped)."""
        p, s = self.params, self.state
        a_norm = min(max(float(action[0]), -1.0), 1.0)
        steer = min(max(float(action[1]), -1.0), 1.0) * p.max_steer_rad
        accel = a_norm * (p.max_accel_mps2 if a_norm >= 0 else p.max_brake_mps2)
        lr = 0.5 * p.wheelbase_m
        beta = math.atan(0.5 * math.tan(steer))  # lr / wheelbase = 1/2
        v = s.speed_mps
        x = s.x + v * math.cos(s.heading + beta) * p.dt_s
        y = s.y + v * math.sin(s.heading + beta) * p.dt_s
        heading = s.heading + v / lr * math.sin(beta) * p.dt_s
        heading = (heading + math.pi) % (2.0 * math.pi) - math.pi
        v = min(max(v + accel * p.dt_s, 0.0), p.max_speed_mps)
        self.state = EgoState(x, y, heading, v, steer)
        return self.state

    def set_pose(self, x: float, y: float, heading: float, speed_mps: float, steer_rad: float | None = None) -> EgoState:
        """Put the ego at a given pose (log replay); steering kept unless given."""
        steer = self.state.steer_rad if steer_rad is None else float(np.clip(steer_rad, -self.params.max_steer_rad,
                                                                               self.params.max_steer_rad))
        self.state = EgoState(float(x), float(y), float(heading), float(speed_mps), steer)
        return self.state
