"""MetaDrive 0.4.3's ego as a response model: its `DefaultVehicle` (a Bullet ray-cast vehicle) without Bullet.

Why: under `task="metadrive"` the agent must live in the vehicle the study's agents lived in. That vehicle is
a 1,100 kg box of 4.515 x 1.852 m on four ray-cast wheels (front axle 1.052 m ahead of the centre, rear
axle 1.417 m behind), steered up to 40 degrees, driven by an engine force per wheel and a brake impulse per
wheel whose maxima MetaDrive draws per scenario, with the engine cut above 80 km/h. The pieces here:

- `metadrive_vehicle_forces(i)`: the engine and brake forces MetaDrive draws for scenario index i, the same
  numbers (its seeding chain reproduced, see `_legacy_seeded`).
- `MetaDriveEgoParams`: the vehicle's facts and the constants fitted to MetaDrive's measured response
  (`benchmarks/peers/fit_metadrive_ego.py` writes them to `metadrive_ego_fit.json`, read by `load_fit`).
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
    half_track_m: float = 0.815
    """Wheel contact points beside the centre line."""
    max_steer_rad: float = math.radians(40.0)
    engine_cut_mps: float = 80.0 * KMH
    """Above this speed at the start of a step the engine force is 0 for the step (a cut, not a cap)."""
    coast_brake_impulse: float = 2.0
    """The brake MetaDrive sets on each wheel whenever throttle_brake >= 0 (acts only while the engine force is 0)."""
    forward_factor: float = 0.5
    """Weight of the forward impulse in the tyre's slide test (Bullet's ray-cast vehicle)."""
    dt_s: float = 0.1
    substeps: int = 5
    gravity_mps2: float = 9.81
    # ---- fitted (benchmarks/peers/fit_metadrive_ego.py); the defaults are the physical first guesses
    engine_gain: float = 1.0
    """Scale of the engine impulse (engine force x substep, per wheel)."""
    brake_gain: float = 1.0
    """Scale of the brake (the most rolling-friction impulse a wheel may take in a substep)."""
    friction_slip: float = 0.9
    """Tyre friction: a wheel's impulse is limited to its load x substep x this (MetaDrive's wheel_friction)."""
    contact_damping: float = 0.2
    """Share of a wheel's sideways velocity its side impulse removes in a substep (Bullet's bilateral damping)."""
    inertia_scale: float = 1.0
    """Yaw inertia over a uniform box's, m (l^2 + w^2) / 12."""
    cg_height_m: float = 0.5
    """Height of the centre of mass for the load moved between the axles by braking and accelerating."""
    drag_per_s: float = 0.0
    """Linear velocity damping (1/s)."""
    spawn_speed_loss_mps: float = 0.0
    """Speed MetaDrive's ego loses in the first step after its spawn (it is dropped onto its wheels; that step's
    first substep also does not move it, modelled as `spawn_substeps`)."""
    spawn_substeps: int = 1
    """Substeps of the first step after a spawn in which the pose does not move."""

    def __post_init__(self) -> None:
        checks.positive_float(self, "mass_kg", "length_m", "width_m", "front_axle_m", "rear_axle_m", "half_track_m",
                              "engine_cut_mps", "dt_s", "engine_gain", "brake_gain", "friction_slip",
                              "contact_damping", "inertia_scale", "gravity_mps2")
        checks.positive_int(self, "substeps")
        checks.require(min(self.cg_height_m, self.drag_per_s, self.spawn_speed_loss_mps, self.spawn_substeps) >= 0,
                       "MetaDriveEgoParams", "cg_height_m/drag_per_s/spawn_speed_loss_mps/spawn_substeps", "must be >= 0",
                       (self.cg_height_m, self.drag_per_s, self.spawn_speed_loss_mps, self.spawn_substeps))

    @property
    def wheelbase_m(self) -> float:
        return self.front_axle_m + self.rear_axle_m

    @property
    def yaw_inertia(self) -> float:
        return self.inertia_scale * self.mass_kg * (self.length_m ** 2 + self.width_m ** 2) / 12.0

    def ego_params(self) -> EgoParams:
        """The `EgoParams` the env reads (footprint, steering, speed scale) for this vehicle, whatever the log says;
        the acceleration limits are nominal (mean forces), for display only."""
        e_mean, b_mean = sum(ENGINE_FORCE_N) / 2, sum(BRAKE_FORCE_N) / 2
        h = self.dt_s / self.substeps
        brake = min(self.brake_gain * 4 * b_mean / (self.mass_kg * h),
                    self.friction_slip * self.gravity_mps2 / self.forward_factor)
        return EgoParams(length_m=self.length_m, width_m=self.width_m, wheelbase_m=self.wheelbase_m,
                         max_accel_mps2=self.engine_gain * 4 * e_mean / self.mass_kg, max_brake_mps2=brake,
                         max_steer_rad=self.max_steer_rad, max_speed_mps=self.engine_cut_mps, dt_s=self.dt_s)


FITTED = ("engine_gain", "brake_gain", "friction_slip", "contact_damping", "inertia_scale", "cg_height_m",
          "drag_per_s", "spawn_speed_loss_mps")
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
    """MetaDrive's ego response: a planar rigid body on four wheels with Bullet's ray-cast tyre rules.

    `step([steering, throttle_brake])`, each clipped to [-1, 1]: steering x 40 degrees front-wheel angle
    (positive left); throttle_brake >= 0 is engine force on all four wheels, < 0 brake (no reverse). Each of
    the 5 substeps: the pose moves with the velocity, then every wheel's impulse acts, computed from the same
    velocity as Bullet does: sideways, `contact_damping` of the wheel's sideways velocity; forward, the engine
    impulse, or else rolling friction up to the brake; both scaled down together when they pass the wheel's
    friction limit (load x substep x `friction_slip`, the forward one weighted by `forward_factor`).
    The state's `speed_mps` is the planar speed; `steer_rad` the front-wheel angle.
    """

    def __init__(self, params: MetaDriveEgoParams, state: EgoState, scenario_index: int = 0) -> None:
        self.params = params
        self.scenario_index = int(scenario_index)
        self.max_engine_force_n, self.max_brake_force_n = metadrive_vehicle_forces(self.scenario_index)
        p = params
        self._wheels = [(p.front_axle_m, p.half_track_m, True), (p.front_axle_m, -p.half_track_m, True),
                        (-p.rear_axle_m, p.half_track_m, False), (-p.rear_axle_m, -p.half_track_m, False)]
        self.set_pose(state.x, state.y, state.heading, state.speed_mps, state.steer_rad)
        self._spawned = True  # the episode's first step is MetaDrive's first after the spawn

    def step(self, action: np.ndarray) -> EgoState:
        """Advance one `dt_s` (5 substeps) under MetaDrive's action [steering, throttle_brake]."""
        p, s = self.params, self.state
        steer = min(max(float(action[0]), -1.0), 1.0) * p.max_steer_rad
        pedal = min(max(float(action[1]), -1.0), 1.0)
        engine = p.engine_gain * self.max_engine_force_n * pedal if pedal > 0 and s.speed_mps <= p.engine_cut_mps else 0.0
        brake = p.brake_gain * self.max_brake_force_n * -pedal if pedal < 0 else p.coast_brake_impulse
        h = p.dt_s / p.substeps
        x, y, heading = s.x, s.y, s.heading
        frozen = p.spawn_substeps if self._spawned else 0
        if self._spawned and p.spawn_speed_loss_mps > 0:
            v = math.hypot(self.vx, self.vy)
            keep = max(v - p.spawn_speed_loss_mps, 0.0) / v if v > 0 else 0.0
            self.vx, self.vy = self.vx * keep, self.vy * keep
        self._spawned = False
        wheels = self._wheel_geometry(steer)
        for k in range(p.substeps):
            if k >= frozen:
                x += self.vx * h
                y += self.vy * h
                heading += self.yaw_rate * h
            self._impulses(heading, wheels, engine, brake, h)
        heading = (heading + math.pi) % (2.0 * math.pi) - math.pi
        self.state = EgoState(x, y, heading, math.hypot(self.vx, self.vy), steer)
        return self.state

    def _wheel_geometry(self, steer: float) -> list[tuple]:
        """Per wheel for this step's steering: position, forward direction (its axle is (-fy, fx)), the effective
        masses of a side and a forward impulse at its contact point, and whether it is a front wheel."""
        m, inertia = self.params.mass_kg, self.params.yaw_inertia
        cd, sd = math.cos(steer), math.sin(steer)
        out = []
        for xw, yw, front in self._wheels:
            fx, fy = (cd, sd) if front else (1.0, 0.0)
            arm_side, arm_fwd = xw * fx + yw * fy, xw * fy - yw * fx  # moment arms of side and forward impulses
            out.append((xw, yw, fx, fy, 1.0 / (1.0 / m + arm_side * arm_side / inertia),
                        1.0 / (1.0 / m + arm_fwd * arm_fwd / inertia), front))
        return out

    def _impulses(self, heading: float, wheels: list[tuple], engine: float, brake: float, h: float) -> None:
        """One substep of the four wheels' impulses on the body velocity (body frame: u forward, w left)."""
        p = self.params
        c, sn = math.cos(heading), math.sin(heading)
        u, w, r = c * self.vx + sn * self.vy, -sn * self.vx + c * self.vy, self.yaw_rate
        m, inertia = p.mass_kg, p.yaw_inertia
        transfer = m * self._accel * p.cg_height_m / p.wheelbase_m  # load moved rearwards by accelerating
        load_front = max(0.5 * (m * p.gravity_mps2 * p.rear_axle_m / p.wheelbase_m - transfer), 0.0)
        load_rear = max(0.5 * (m * p.gravity_mps2 * p.front_axle_m / p.wheelbase_m + transfer), 0.0)
        du = dw = dr = 0.0
        for xw, yw, fx, fy, side_mass, fwd_mass, front in wheels:
            vu, vw = u - r * yw, w + r * xw  # contact point velocity
            side = -p.contact_damping * (-fy * vu + fx * vw) * side_mass
            if engine != 0.0:
                fwd = engine * h
            else:
                fwd = min(max(-(fx * vu + fy * vw) * fwd_mass / 4.0, -brake), brake)
            limit = (load_front if front else load_rear) * h * p.friction_slip
            size = math.hypot(p.forward_factor * fwd, side)
            if size > limit and side != 0.0:
                scale = limit / size
                fwd, side = fwd * scale, side * scale
            ju, jw = fx * fwd - fy * side, fy * fwd + fx * side
            du += ju / m
            dw += jw / m
            dr += (xw * jw - yw * ju) / inertia
        self._accel = du / h
        damp = max(1.0 - p.drag_per_s * h, 0.0)
        u, w, r = (u + du) * damp, (w + dw) * damp, r + dr
        self.vx, self.vy, self.yaw_rate = c * u - sn * w, sn * u + c * w, r

    def push(self, dx: float, dy: float, normal: tuple[float, float], normal_speed_mps: float) -> EgoState:
        """A contact with a body the log moves: the ego is moved by (dx, dy) and its velocity along `normal`
        raised to `normal_speed_mps` where it is slower (an inelastic contact with an unmovable body)."""
        nx, ny = normal
        gap = normal_speed_mps - (self.vx * nx + self.vy * ny)
        if gap > 0.0:
            self.vx, self.vy = self.vx + gap * nx, self.vy + gap * ny
        s = self.state
        self.state = EgoState(s.x + dx, s.y + dy, s.heading, math.hypot(self.vx, self.vy), s.steer_rad)
        return self.state

    def set_pose(self, x: float, y: float, heading: float, speed_mps: float, steer_rad: float | None = None) -> EgoState:
        """Put the ego at a given pose, moving along its heading (log replay); steering kept unless given."""
        old = getattr(self, "state", None)
        steer = (old.steer_rad if old is not None else 0.0) if steer_rad is None else float(
            np.clip(steer_rad, -self.params.max_steer_rad, self.params.max_steer_rad))
        v = max(float(speed_mps), 0.0)
        self.vx, self.vy, self.yaw_rate, self._accel = v * math.cos(heading), v * math.sin(heading), 0.0, 0.0
        self._spawned = False
        self.state = EgoState(float(x), float(y), float(heading), v, steer)
        return self.state
