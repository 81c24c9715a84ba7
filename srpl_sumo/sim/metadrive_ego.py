"""MetaDrive 0.4.3's ego as a response model: its `DefaultVehicle` (a Bullet ray-cast vehicle) without Bullet.

Why: under `task="metadrive"` the agent must live in the vehicle the study's agents lived in. That vehicle is
a 1,100 kg box of 4.515 x 1.852 m on four ray-cast wheels (front axle 1.052 m ahead of the centre, rear
axle 1.417 m behind), steered up to 40 degrees, driven by an engine force per wheel and a brake impulse per
wheel whose maxima MetaDrive draws per scenario, with the engine cut above 80 km/h. The pieces here:

- `metadrive_vehicle_forces(i)`: the engine and brake forces MetaDrive draws for scenario index i, the same
  numbers (its seeding chain reproduced, see `_legacy_seeded`).
- `MetaDriveEgoParams`: the vehicle's facts and the constants fitted to MetaDrive's measured response
  (`benchmarks/fit_metadrive_ego.py` writes them to `metadrive_ego_fit.json`, read by `load_fit`).
- `MetaDriveEgo`: the same interface as `sim.ego.BicycleModel` (`step`, `set_pose`, `.state`), but the
  action is MetaDrive's [steering, throttle_brake] and the step is 5 substeps of 0.02 s, as MetaDrive's.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..utils import checks
from .ego import EgoParams, EgoState

FIT_FILE = Path(__file__).with_name("metadrive_ego_fit.json")
KMH = 1.0 / 3.6
ENGINE_FORCE_N = (850.0, 750.0)
"""MetaDrive's `BoxSpace(750, 850)` for `max_engine_force`, as its `Box` draws it: low 850, high 750."""
BRAKE_FORCE_N = (180.0, 80.0)
"""The same for `max_brake_force` (`BoxSpace(80, 180)`); both are drawn from one uniform number."""


def _legacy_seeded(seed: int) -> np.random.RandomState:
    """A `RandomState` seeded as MetaDrive seeds every generator (gym's old `seeding`): the seed's decimal text
    is hashed with SHA-512, the first 8 bytes read as a little-endian integer and fed as 32-bit words."""
    digest = hashlib.sha512(str(int(seed) % 2**64).encode()).digest()[:8]
    big = int.from_bytes(digest, "little")
    words = []
    while big > 0:
        big, word = divmod(big, 2**32)
        words.append(word)
    rng = np.random.RandomState()
    rng.seed(words or [0])
    return rng


@lru_cache(maxsize=4096)
def metadrive_vehicle_forces(scenario_index: int) -> tuple[float, float]:
    """(max_engine_force_N, max_brake_force_N) of MetaDrive's ego in scenario `scenario_index` (its seed).

    MetaDrive seeds its engine with the scenario index; the ego's spawn takes the engine's first draw in
    [0, 65536) as the vehicle's seed; the vehicle draws a seed in [0, 1e6) for its parameter space, whose
    boxes are all seeded with it and each draw one uniform number (float32 results).
    """
    checks.require(int(scenario_index) >= 0, "metadrive_vehicle_forces", "scenario_index", "must be >= 0",
                   scenario_index)
    vehicle_seed = int(_legacy_seeded(int(scenario_index)).randint(0, 65536))
    space_seed = int(_legacy_seeded(vehicle_seed).randint(0, int(1e6)))
    u = float(_legacy_seeded(space_seed).random_sample())
    engine = float(np.float32(ENGINE_FORCE_N[0] + (ENGINE_FORCE_N[1] - ENGINE_FORCE_N[0]) * u))
    brake = float(np.float32(BRAKE_FORCE_N[0] + (BRAKE_FORCE_N[1] - BRAKE_FORCE_N[0]) * u))
    return engine, brake


@dataclass(frozen=True)
class MetaDriveEgoParams:
    """MetaDrive's `DefaultVehicle` (facts from its source) and the response constants fitted to it."""

    mass_kg: float = 1100.0
    length_m: float = 4.515
    width_m: float = 1.852
    front_axle_m: float = 1.05234
    """Front axle ahead of the centre."""
    rear_axle_m: float = 1.4166
    """Rear axle behind the centre."""
    max_steer_rad: float = math.radians(40.0)
    engine_cut_mps: float = 80.0 * KMH
    """Above this speed at the start of a step the engine force is 0 for the step (a cut, not a cap)."""
    dt_s: float = 0.1
    substeps: int = 5
    # ---- fitted (benchmarks/fit_metadrive_ego.py); the defaults are the physical first guesses
    engine_gain: float = 1.0
    """Acceleration = engine_gain x 4 x engine force x throttle / mass."""
    coast_decel_mps2: float = 0.3
    """Deceleration with the engine force 0 and no brake asked (MetaDrive then sets a brake of 2 per wheel)."""
    brake_gain: float = 1.0
    """Braking deceleration = brake_gain x 4 x brake force x |brake| / (mass x 0.02 s) (a per-substep impulse
    limit per wheel), up to `brake_cap_mps2`."""
    brake_cap_mps2: float = 18.0
    drag_per_s: float = 0.0
    """Linear speed damping (1/s)."""
    lateral_accel_max_mps2: float = 8.8
    """Lateral acceleration at which the tyres slide (0.9 friction x g); the yaw rate is limited to it."""
    yaw_lag_s: float = 0.0
    """First-order lag of the yaw rate behind its steady value (0: none)."""
    slip_gain: float = 1.0
    """Scale of the centre's slip angle against the kinematic bicycle's."""

    def __post_init__(self) -> None:
        checks.positive_float(self, "mass_kg", "length_m", "width_m", "front_axle_m", "rear_axle_m", "engine_cut_mps",
                              "dt_s", "engine_gain", "brake_gain", "brake_cap_mps2", "lateral_accel_max_mps2")
        checks.positive_int(self, "substeps")
        checks.require(self.coast_decel_mps2 >= 0 and self.drag_per_s >= 0 and self.yaw_lag_s >= 0,
                       "MetaDriveEgoParams", "coast_decel_mps2/drag_per_s/yaw_lag_s", "must be >= 0",
                       (self.coast_decel_mps2, self.drag_per_s, self.yaw_lag_s))

    @property
    def wheelbase_m(self) -> float:
        return self.front_axle_m + self.rear_axle_m

    def ego_params(self) -> EgoParams:
        """The `EgoParams` the env reads (footprint, steering, speed scale) for this vehicle, whatever the log says."""
        e_mean, b_mean = sum(ENGINE_FORCE_N) / 2, sum(BRAKE_FORCE_N) / 2
        return EgoParams(length_m=self.length_m, width_m=self.width_m, wheelbase_m=self.wheelbase_m,
                         max_accel_mps2=self.engine_gain * 4 * e_mean / self.mass_kg,
                         max_brake_mps2=min(self.brake_cap_mps2, self.brake_gain * 4 * b_mean
                                            / (self.mass_kg * self.dt_s / self.substeps)),
                         max_steer_rad=self.max_steer_rad, max_speed_mps=self.engine_cut_mps, dt_s=self.dt_s)


FITTED = ("engine_gain", "coast_decel_mps2", "brake_gain", "brake_cap_mps2", "drag_per_s", "lateral_accel_max_mps2",
          "yaw_lag_s", "slip_gain")
"""The fields `fit_metadrive_ego.py` fits and writes."""


@lru_cache(maxsize=4)
def load_fit(path: str | None = None) -> MetaDriveEgoParams:
    """The params with the fitted constants of `metadrive_ego_fit.json` (one-line error naming a bad field)."""
    file = Path(path) if path else FIT_FILE
    try:
        data = json.loads(file.read_text())
        constants = data["constants"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{file}: constants: cannot read the fitted constants ({e})") from e
    known = {f.name for f in fields(MetaDriveEgoParams)}
    unknown = sorted(set(constants) - known)
    if unknown:
        raise ValueError(f"{file}: constants.{unknown[0]}: not a MetaDriveEgoParams field")
    return replace(MetaDriveEgoParams(), **{k: float(v) for k, v in constants.items()})


class MetaDriveEgo:
    """MetaDrive's ego response: force-driven speed, a bicycle at the centre limited by tyre friction.

    `step([steering, throttle_brake])`, each clipped to [-1, 1]: steering x 40 degrees front-wheel angle
    (positive left); throttle_brake >= 0 is engine force, < 0 brake (no reverse). The state's `speed_mps`
    is never negative; `steer_rad` is the front-wheel angle.
    """

    def __init__(self, params: MetaDriveEgoParams, state: EgoState, scenario_index: int = 0) -> None:
        self.params = params
        self.state = state
        self.scenario_index = int(scenario_index)
        self.max_engine_force_n, self.max_brake_force_n = metadrive_vehicle_forces(self.scenario_index)
        self.yaw_rate = 0.0

    def step(self, action: np.ndarray) -> EgoState:
        """Advance one `dt_s` (5 substeps) under MetaDrive's action [steering, throttle_brake]."""
        p, s = self.params, self.state
        steer = min(max(float(action[0]), -1.0), 1.0) * p.max_steer_rad
        pedal = min(max(float(action[1]), -1.0), 1.0)
        h = p.dt_s / p.substeps
        accel = self._longitudinal(pedal, s.speed_mps, h)
        tan_d = math.tan(steer)
        beta = math.atan(p.slip_gain * p.rear_axle_m / p.wheelbase_m * tan_d)
        x, y, heading, v, r = s.x, s.y, s.heading, s.speed_mps, self.yaw_rate
        for _ in range(p.substeps):
            v_new = max(v + (accel - p.drag_per_s * v) * h, 0.0)
            target = v * math.cos(beta) * tan_d / p.wheelbase_m
            if v > 0.1:
                limit = p.lateral_accel_max_mps2 / v
                target = min(max(target, -limit), limit)
            r = target if p.yaw_lag_s <= 0 else r + (target - r) * min(1.0, h / p.yaw_lag_s)
            x += v * math.cos(heading + beta) * h
            y += v * math.sin(heading + beta) * h
            heading += r * h
            v = v_new
        heading = (heading + math.pi) % (2.0 * math.pi) - math.pi
        self.yaw_rate = r
        self.state = EgoState(x, y, heading, v, steer)
        return self.state

    def _longitudinal(self, pedal: float, speed_mps: float, h: float) -> float:
        """Acceleration for the step: engine (cut above 80 km/h, checked once a step as MetaDrive does), coast
        or brake."""
        p = self.params
        if pedal > 0 and speed_mps <= p.engine_cut_mps:
            return p.engine_gain * 4.0 * self.max_engine_force_n * pedal / p.mass_kg
        if pedal >= 0:
            return -p.coast_decel_mps2 if speed_mps > 0 else 0.0
        brake = p.brake_gain * 4.0 * self.max_brake_force_n * -pedal / (p.mass_kg * h)
        return -min(brake, p.brake_cap_mps2) if speed_mps > 0 else 0.0

    def set_pose(self, x: float, y: float, heading: float, speed_mps: float, steer_rad: float | None = None) -> EgoState:
        """Put the ego at a given pose (log replay); steering kept unless given, yaw rate reset."""
        steer = self.state.steer_rad if steer_rad is None else float(np.clip(steer_rad, -self.params.max_steer_rad,
                                                                               self.params.max_steer_rad))
        self.yaw_rate = 0.0
        self.state = EgoState(float(x), float(y), float(heading), max(float(speed_mps), 0.0), steer)
        return self.state
