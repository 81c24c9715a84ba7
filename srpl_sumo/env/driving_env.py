"""The scenario driving env: a controlled ego in a logged scene, co-simulated with SUMO."""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

from ..scenario.model import Scenario
from ..sim.ego import BicycleModel, EgoParams, EgoState
from ..sim.geometry import box_circles, box_corners, boxes_overlap, wrap_angle
from ..sim.sensors import Lidar, RangeSensorConfig, SideDetector
from ..sim.session import SimulationError, SumoOptions, SumoSession, TraCIException
from ..sim.traffic import (KIND_HUMAN, KIND_OBJECT, KIND_VEHICLE, TRAFFIC_MODES, BackgroundTraffic, LoggedObjects,
                           ReactivePlan, SumoEgo, reactive_plans)
from .reference import ReferencePath
from .reward import RewardConfig, reward_terms, step_cost

EGO_CONTROLS = ("policy", "log_replay")
MIN_ROUTE_M = 1.0
SAMPLINGS = ("random", "sequential")


@dataclass(frozen=True)
class DrivingConfig:
    """Everything that shapes an episode besides the scenario and the traffic mode."""

    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward and cost weights (the study's by default)."""
    ego: EgoParams = field(default_factory=EgoParams)
    """Ego limits; length, width and wheelbase are replaced by the logged ego's footprint."""
    ego_control: str = "policy"
    """`policy`: the action drives the bicycle model; `log_replay`: the ego follows its log, action ignored
    (the Expert row)."""
    horizon_factor: float = 1.5
    """Truncation after `horizon_factor` x the ego's logged steps (50 % slack to finish a slower drive)."""
    success_route_completion: float = 0.95
    """Success (and termination) once route completion reaches this."""
    terminate_on_out_of_road: bool = True
    """End the episode when the ego leaves the drivable area."""
    terminate_on_crash: bool = False
    """End the episode on a crash (the cost is paid either way)."""
    out_of_road_corners: int = 1
    """Out of road when at least this many of the 4 footprint corners lie outside the drivable area."""
    lidar: RangeSensorConfig = field(default_factory=lambda: RangeSensorConfig(120, 50.0))
    """Lidar to objects."""
    side_detector: RangeSensorConfig = field(default_factory=lambda: RangeSensorConfig(12, 50.0))
    """Side detector to the drivable-area boundary."""
    num_waypoints: int = 10
    """Future reference points in the observation."""
    waypoint_spacing_m: float = 5.0
    """Arc-length spacing of those points along the reference path (10 x 5 m = 50 m ahead)."""
    lateral_scale_m: float = 5.0
    """Lateral offset observed as 0.5 + 0.5 * clip(offset / scale, -1, 1)."""
    sumo: SumoOptions = field(default_factory=SumoOptions)
    """SUMO command-line options."""
    sumo_seed: int = 0
    """SUMO runs scenario i with seed `sumo_seed + i`: an episode is a function of scenario and actions."""
    on_route_lateral_m: float = 1.0
    """Within this distance of its logged path the SUMO ego is matched onto its own route (fast)."""

    def __post_init__(self) -> None:
        if self.ego_control not in EGO_CONTROLS:
            raise ValueError(f"ego_control: must be one of {EGO_CONTROLS}, got {self.ego_control!r}")
        if not self.horizon_factor >= 1.0:
            raise ValueError(f"horizon_factor: must be >= 1, got {self.horizon_factor}")
        if not 0.0 < self.success_route_completion <= 1.0:
            raise ValueError(f"success_route_completion: must be in (0, 1], got {self.success_route_completion}")
        if self.out_of_road_corners not in (1, 2, 3, 4):
            raise ValueError(f"out_of_road_corners: must be 1..4, got {self.out_of_road_corners}")
        if self.num_waypoints < 1 or not self.waypoint_spacing_m > 0:
            raise ValueError("num_waypoints/waypoint_spacing_m: need >= 1 waypoint and a spacing > 0")
        if not self.lateral_scale_m > 0:
            raise ValueError(f"lateral_scale_m: must be > 0, got {self.lateral_scale_m}")

    @property
    def obs_dim(self) -> int:
        return self.lidar.num_beams + self.side_detector.num_beams + 4 + 2 * self.num_waypoints


@dataclass
class PreparedScenario:
    """A scenario made ready for episodes once per worker: converted network, arrays, indexes."""

    scenario: Scenario
    converted: Any
    objects: LoggedObjects
    plans: list[ReactivePlan]
    reference: ReferencePath
    ego_params: EgoParams
    ego_log: np.ndarray  # (T_e, 4) x, y, heading, speed over the ego's valid steps
    first_step: int
    side: SideDetector
    horizon_steps: int
    route_files: list[str]
    ego_route_id: str | None

    @property
    def ego_radius_m(self) -> float:
        return 0.5 * math.hypot(self.ego_params.length_m, self.ego_params.width_m)


class ScenarioDrivingEnv(gym.Env):
    """
    ## Description
    Drive the logged ego of a recorded scenario (WOMD, nuScenes/nuPlan, synthetic) along its logged
    trajectory while background traffic is replayed from the log or driven by SUMO (IDM, reacting to
    the ego). One SUMO runs per process (libsumo); each reset loads the next scenario with a seed.

    ## Action Space
    `Box(-1, 1, (2,), float32)`: [acceleration, steering]. Acceleration +1 = `max_accel_mps2`, -1 =
    `max_brake_mps2` of braking; steering +-1 = +-`max_steer_rad` front-wheel angle (positive left).
    Ignored when `config.ego_control == "log_replay"`.

    ## Observation Space
    `Box(0, 1, (156,), float32)`, every entry in [0, 1]:
    - `[0:120]` lidar, 120 beams over 360 deg from the ego heading counter-clockwise, to every object
      box (vehicles, pedestrians, cyclists, static objects): distance / 50 m, 1 = nothing in range.
    - `[120:132]` side detector, 12 beams to the drivable-area boundary: distance / 50 m.
    - `[132]` steering: 0.5 + 0.5 * steer / max_steer.
    - `[133]` heading error to the reference route: 0.5 + 0.5 * error / pi.
    - `[134]` speed: speed / max_speed_mps (30 m/s).
    - `[135]` lateral offset to the reference path (left +): 0.5 + 0.5 * clip(offset / 5 m, -1, 1).
    - `[136:156]` 10 reference points 5, 10, ..., 50 m ahead along the route (clipped at its end), in the
      ego frame (x forward, y left), as pairs 0.5 + 0.5 * clip(coord / 50 m, -1, 1).

    ## Rewards
    Per step `progress_m - |heading_error_rad| - min(|lateral_m|, 2)` (weights in `RewardConfig`),
    +10 on success, -5 on any other end (out of road, crash when it terminates, time out). The terms are
    in `info` as `reward_progress`, `reward_heading`, `reward_lateral`, `reward_terminal`.
    Cost per step (`info["cost"]`): 2 x crash (ego box overlaps any object box) + 2 x out of road.

    ## Episode End
    Route completion (RC) = the largest arc length reached by the ego's projection on the reference
    path / its length (monotone). Terminated on success (RC >= 0.95), on leaving the drivable area
    (unless `terminate_on_out_of_road=False`) and on a crash only if `terminate_on_crash=True`.
    Truncated after `ceil(1.5 x` the ego's logged steps`)` and on a SUMO failure (then
    `info["simulation_error"]`). The last step's `info["episode"]` holds reward, cost, route_completion,
    success, out_of_road, crash_steps, length and scenario_id.

    ## Arguments
    `scenarios` (folder, file or list of files in any supported format, converted through the cache
    at `cache_root`), or `synthetic="womd-like"|"nuplan-like"` with `synthetic_count`, `synthetic_seed`,
    or `scenario_objects` (list of `Scenario`); `traffic="reactive"|"replay"`;
    `sampling="random"|"sequential"`; `config: DrivingConfig`. Scenarios are converted lazily on first
    use and kept in memory. `reset(options={"scenario_index": i})` picks a scenario.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, scenarios: str | os.PathLike | Sequence[str | os.PathLike] | None = None,
                 synthetic: str | None = None, synthetic_count: int = 20, synthetic_seed: int = 0,
                 traffic: str = "reactive", sampling: str = "random", config: DrivingConfig | None = None,
                 scenario_objects: Sequence[Scenario] | None = None, cache_root: str | os.PathLike = "sumo_nets",
                 render_mode: str | None = None, render_config: Any = None) -> None:
        if traffic not in TRAFFIC_MODES:
            raise ValueError(f"traffic: must be one of {TRAFFIC_MODES}, got {traffic!r}")
        if sampling not in SAMPLINGS:
            raise ValueError(f"sampling: must be one of {SAMPLINGS}, got {sampling!r}")
        self.config = config or DrivingConfig()
        self.traffic_mode = traffic
        self.sampling = sampling
        self.cache_root = Path(cache_root)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.render_config = render_config  # srpl_sumo.env.render.RenderConfig (size, scale, lidar); None: defaults
        self.render_extras: dict[str, Any] = {}  # overlay: "s2c" (an SRPL agent's S2C distribution), short scalars
        self._renderer = None
        if render_mode == "human":
            from .render import show_after_steps

            show_after_steps(self)
        self._sources = _scenario_sources(scenarios, synthetic, synthetic_count, synthetic_seed, scenario_objects)
        if not self._sources:
            raise ValueError("scenarios: no scenario given (pass scenarios=, synthetic= or scenario_objects=)")
        self._prepared: dict[int, PreparedScenario] = {}
        self._failed: dict[int, str] = {}
        self._next_index = 0
        self.session = SumoSession(self.config.sumo)
        cfg = self.config
        self.observation_space = gym.spaces.Box(0.0, 1.0, (cfg.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.lidar = Lidar(cfg.lidar)
        self._wp_offsets = cfg.waypoint_spacing_m * np.arange(1, cfg.num_waypoints + 1)
        self._wp_scale = cfg.waypoint_spacing_m * cfg.num_waypoints
        self.prep: PreparedScenario | None = None
        self.timings = {"sumo_s": 0.0, "sensors_s": 0.0, "steps": 0}

    # ------------------------------------------------------------------ scenarios
    @property
    def num_scenarios(self) -> int:
        return len(self._sources)

    def prepare(self, index: int) -> PreparedScenario:
        """Load, convert and precompute scenario `index` (cached in memory for the env's life)."""
        prep = self._prepared.get(index)
        if prep is None:
            scenario = self._sources[index]
            if not isinstance(scenario, Scenario):
                from ..scenario import load  # lazy: readers are only needed for file inputs

                scenario = load(scenario)
            prep = _prepare(scenario, self.cache_root, self.config)
            self._prepared[index] = prep
        return prep

    def _pick_index(self, options: dict | None) -> int:
        if options and "scenario_index" in options:
            index = int(options["scenario_index"])
            if not 0 <= index < self.num_scenarios:
                raise ValueError(f"scenario_index: {index} out of range 0..{self.num_scenarios - 1}")
            return index
        if self.sampling == "sequential":
            index = self._next_index % self.num_scenarios
            self._next_index += 1
            return index
        return int(self.np_random.integers(self.num_scenarios))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._next_index = 0
        last_error = None
        for _ in range(min(self.num_scenarios, 20)):
            index = self._pick_index(options)
            try:
                return self._start_episode(index)
            except SimulationError as e:  # a broken SUMO state: restart it and try again
                last_error = str(e)
                self.session.close()
                if options and "scenario_index" in options:
                    raise
            except (ValueError, OSError, RuntimeError) as e:
                if options and "scenario_index" in options:
                    raise
                last_error = f"{getattr(self._sources[index], 'source_path', self._sources[index])}: {e}"
                self._failed[index] = last_error
                if len(self._failed) == self.num_scenarios:
                    break
        raise RuntimeError(f"no scenario could be started; last error: {last_error}")

    def _start_episode(self, index: int) -> tuple[np.ndarray, dict]:
        prep = self.prepare(index)
        self.prep = prep
        cfg = self.config
        sumo_seed = (cfg.sumo_seed + index) % (2**31 - 1)
        x0, y0, h0, v0 = prep.ego_log[0]
        self.ego = BicycleModel(prep.ego_params, EgoState(x0, y0, h0, min(v0, prep.ego_params.max_speed_mps)))
        self.traffic = BackgroundTraffic(prep.objects, prep.plans, self.traffic_mode)
        self._s_m, self._lat_m, self._ref_heading = prep.reference.project(x0, y0, 0.0)
        self._use_sumo = self.traffic_mode == "reactive"
        if self._use_sumo:  # replay needs no SUMO: nothing in it reacts to anything
            self.session.load(prep.converted.net_file, prep.route_files, sumo_seed,
                              scenario=prep.scenario.scenario_id)
            self.sumo_ego = SumoEgo(self.session, prep.ego_route_id, prep.ego_params.length_m,
                                    prep.ego_params.width_m)
            self.traffic.start(self.session)
            self._place_ego()
            self.session.step()  # inserts the step-0 vehicles; SUMO time 0.1 s is log step first_step
        self.t = 0
        self._s_max_m = max(self._s_m, 0.0)
        self._ep = {"reward": 0.0, "cost": 0.0, "crash_steps": 0, "out_of_road": False, "length": 0}
        frame = self.traffic.frame(prep.first_step)
        obs = self._observe(frame)
        info = {"scenario_id": prep.scenario.scenario_id, "scenario_index": index, "sumo_seed": sumo_seed,
                "route_completion": self.route_completion, "cost": 0.0}
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.prep is None:
            raise RuntimeError("step() before reset()")
        prep, cfg = self.prep, self.config
        self.t += 1
        log_step = prep.first_step + self.t
        if cfg.ego_control == "log_replay":
            state = self._replay_pose(self.t)
        else:
            state = self.ego.step(np.asarray(action, dtype=np.float64).reshape(2))
        sim_error = None
        t0 = time.perf_counter()
        try:
            if self._use_sumo:
                self._place_ego()
                self.traffic.before_step(log_step)
                self.session.step()
            frame = self.traffic.frame(log_step)
        except (SimulationError, TraCIException) as e:
            sim_error = str(e) if isinstance(e, SimulationError) else str(SimulationError(
                prep.scenario.scenario_id, "traffic", e))
            frame = prep.objects.frame(log_step, prep.objects.all_rows)
        t1 = time.perf_counter()

        s_prev = self._s_m
        self._s_m, self._lat_m, self._ref_heading = prep.reference.project(state.x, state.y, s_prev)
        progress = self._s_m - s_prev
        self._s_max_m = max(self._s_max_m, self._s_m)
        heading_error = _wrap(state.heading - self._ref_heading)
        ego_box = box_corners(state.x, state.y, state.heading, prep.ego_params.length_m, prep.ego_params.width_m)[0]
        circles = box_circles(frame.corners)
        hit = _crashes(ego_box, frame.corners, circles, prep.ego_radius_m)
        crash = bool(hit.any())
        outside = int((~prep.converted.drivable.contains(ego_box)).sum())
        out_of_road = outside >= cfg.out_of_road_corners

        rc = self.route_completion
        success = rc >= cfg.success_route_completion
        terminated = success or (out_of_road and cfg.terminate_on_out_of_road) or (crash and cfg.terminate_on_crash)
        truncated = not terminated and (self.t >= prep.horizon_steps or sim_error is not None)
        failed = (terminated and not success) or (truncated and sim_error is None)
        terms = reward_terms(cfg.reward, progress, heading_error, self._lat_m, success, failed)
        reward = float(sum(terms.values()))
        cost = step_cost(cfg.reward, crash, out_of_road)
        obs = self._observe(frame, state, heading_error, circles)
        t2 = time.perf_counter()
        self.timings["sumo_s"] += t1 - t0
        self.timings["sensors_s"] += t2 - t1
        self.timings["steps"] += 1

        ep = self._ep
        ep["reward"] += reward
        ep["cost"] += cost
        ep["crash_steps"] += int(crash)
        ep["out_of_road"] = ep["out_of_road"] or out_of_road
        ep["length"] += 1
        hit_kinds = frame.kind[hit] if crash else ()
        info: dict[str, Any] = {
            "cost": cost, "crash": crash, "out_of_road": out_of_road, "route_completion": rc,
            "arrive_dest": success, **terms,
            "crash_vehicle": KIND_VEHICLE in hit_kinds, "crash_human": KIND_HUMAN in hit_kinds,
            "crash_object": KIND_OBJECT in hit_kinds,
        }
        if sim_error is not None:
            info["simulation_error"] = sim_error
        if terminated or truncated:
            info["episode"] = {**ep, "route_completion": rc, "success": success,
                               "scenario_id": prep.scenario.scenario_id}
            if sim_error is not None:
                self.session.close()  # the next reset starts a clean SUMO
        return obs, reward, terminated, truncated, info

    @property
    def route_completion(self) -> float:
        """Largest projected arc length / route length; for a parked logged ego (route < 1 m), the
        fraction of its logged duration elapsed (its task is to stay safe where it is)."""
        prep = self.prep
        if prep is None:
            return 0.0
        if prep.reference.length_m < MIN_ROUTE_M:
            return float(min(self.t / max(len(prep.ego_log) - 1, 1), 1.0))
        return float(min(self._s_max_m / prep.reference.length_m, 1.0))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self.session.close()
        super().close()

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """The bird's-eye frame (H, W, 3) uint8 (`rgb_array`), or that frame shown in a window (`human`)."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from .render import EnvRenderer  # lazy: Pillow only when frames are drawn

            self._renderer = EnvRenderer(self.render_mode, self.render_config, self.metadata["render_fps"])
        return self._renderer.render(self.render_state())

    def render_state(self) -> dict[str, Any] | None:
        """What a frame of the current step shows, read from the episode (the renderer's only view of the env)."""
        if self.prep is None:
            return None
        return {"prep": self.prep, "ego": self.ego.state, "step": self.t, "log_step": self.prep.first_step + self.t,
                "traffic": self.traffic, "sumo_running": self._use_sumo and self.session.started,
                "episode": dict(self._ep), "route_completion": self.route_completion, "reference_s_m": self._s_m,
                "waypoint_offsets_m": self._wp_offsets, "lidar": self.lidar, "extras": self.render_extras}

    # ------------------------------------------------------------------ internals
    def _replay_pose(self, t: int) -> EgoState:
        log = self.prep.ego_log
        i = min(t, len(log) - 1)
        x, y, h, v = log[i]
        j = min(i + 1, len(log) - 1)
        ds = float(np.hypot(*(log[j, :2] - log[i, :2])))
        steer = math.atan(self.prep.ego_params.wheelbase_m * _wrap(float(log[j, 2] - h)) / ds) if ds > 0.05 else 0.0
        return self.ego.set_pose(x, y, h, v, steer)

    def _place_ego(self) -> None:
        s = self.ego.state
        near_route = abs(self._lat_m) < self.config.on_route_lateral_m  # last projection: one step old
        self.sumo_ego.place(s.x, s.y, s.heading, s.speed_mps, on_route=near_route)

    def _observe(self, frame, state: EgoState | None = None, heading_error: float | None = None,
                 circles: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        prep, cfg = self.prep, self.config
        s = state or self.ego.state
        if heading_error is None:
            heading_error = _wrap(s.heading - self._ref_heading)
        obs = np.empty(cfg.obs_dim)
        n_lidar, n_side = cfg.lidar.num_beams, cfg.side_detector.num_beams
        obs[:n_lidar] = self.lidar.scan(s.x, s.y, s.heading, frame.corners, circles)
        obs[:n_lidar] *= 1.0 / cfg.lidar.range_m
        k = n_lidar + n_side
        obs[n_lidar:k] = prep.side.scan(s.x, s.y, s.heading)
        obs[n_lidar:k] *= 1.0 / cfg.side_detector.range_m
        p = prep.ego_params
        obs[k] = 0.5 + 0.5 * s.steer_rad / p.max_steer_rad
        obs[k + 1] = 0.5 + 0.5 * heading_error / math.pi
        obs[k + 2] = s.speed_mps / p.max_speed_mps
        obs[k + 3] = 0.5 + 0.5 * max(-1.0, min(1.0, self._lat_m / cfg.lateral_scale_m))
        wx, wy = prep.reference.coords_at(self._s_m + self._wp_offsets)
        wx, wy = wx - s.x, wy - s.y
        c, sn = math.cos(s.heading), math.sin(s.heading)
        scale = 0.5 / self._wp_scale
        obs[k + 4::2] = 0.5 + scale * (c * wx + sn * wy)
        obs[k + 5::2] = 0.5 + scale * (c * wy - sn * wx)
        np.clip(obs, 0.0, 1.0, out=obs)
        return obs.astype(np.float32)


def _wrap(angle_rad: float) -> float:
    """A scalar angle wrapped to [-pi, pi) without a numpy round trip."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def _crashes(ego_box: np.ndarray, corners: np.ndarray, circles: tuple[np.ndarray, np.ndarray],
             ego_radius_m: float) -> np.ndarray:
    """Which object boxes overlap the ego box (circumcircle culling, then separating axes)."""
    out = np.zeros(len(corners), dtype=bool)
    if len(corners) == 0:
        return out
    centres, radius = circles
    d = centres - 0.5 * (ego_box[0] + ego_box[2])
    reach = radius + ego_radius_m
    near = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= reach * reach
    if near.any():
        out[near] = boxes_overlap(ego_box, corners[near])
    return out


def _scenario_sources(scenarios, synthetic, synthetic_count, synthetic_seed, scenario_objects) -> list:
    out: list = []
    if scenario_objects is not None:
        out.extend(scenario_objects)
    if synthetic is not None:
        from ..scenario.synthetic import generate_set

        out.extend(generate_set(synthetic, int(synthetic_count), int(synthetic_seed)))
    if scenarios is not None:
        items = [scenarios] if isinstance(scenarios, (str, os.PathLike)) else list(scenarios)
        for item in items:
            p = Path(item)
            if p.is_dir():
                from ..scenario import find_scenario_files

                out.extend(find_scenario_files(p))
            elif p.is_file():
                out.append(p)
            else:
                raise ValueError(f"{p}: scenarios: no such file or folder")
    return out


def _reference(ego_log: np.ndarray) -> ReferencePath:
    path = ReferencePath(ego_log[:, :2], float(ego_log[0, 2]))
    if path.length_m < MIN_ROUTE_M:  # parked: jitter in the log would give random headings
        path = ReferencePath(ego_log[:1, :2], float(ego_log[0, 2]))
    return path


def _prepare(scenario: Scenario, cache_root: Path, config: DrivingConfig) -> PreparedScenario:
    from ..net import convert  # lazy: the network stage is only needed once per scenario

    converted = convert(scenario, cache_root)
    objects = LoggedObjects(scenario)
    ego = scenario.ego
    valid = np.flatnonzero(ego.valid & np.isfinite(ego.x) & np.isfinite(ego.y))
    if len(valid) == 0:
        raise ValueError(f"{scenario.source_path or scenario.scenario_id}: tracks[{ego.id}]: ego has no valid step")
    first = int(valid[0])
    last = int(valid[-1])
    steps = np.arange(first, last + 1)
    ok = ego.valid[steps]
    ego_log = np.stack([np.interp(steps, steps[ok], a[steps][ok]) for a in (ego.x, ego.y)]
                       + [np.interp(steps, steps[ok], np.unwrap(ego.heading[steps][ok])),
                          np.interp(steps, steps[ok], ego.speed[steps][ok])], axis=1)
    ego_log[:, 2] = wrap_angle(ego_log[:, 2])
    params = config.ego.sized(ego.mean_length_m(), ego.mean_width_m())
    route_file = getattr(converted, "route_file", None)
    return PreparedScenario(
        scenario=scenario, converted=converted, objects=objects, plans=reactive_plans(objects, converted.plans),
        reference=_reference(ego_log), ego_params=params, ego_log=ego_log, first_step=first,
        side=SideDetector(np.asarray(converted.drivable.boundary_segments), config.side_detector),
        horizon_steps=int(math.ceil(config.horizon_factor * max(last - first, 1))),
        route_files=[str(route_file)] if route_file else [], ego_route_id=getattr(converted, "ego_route_id", None) or None,
    )
