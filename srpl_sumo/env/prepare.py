"""A scenario made ready for episodes: converted once per worker, then every reset reuses it.

Everything here is a function of the scenario and the config, never of an episode, so the env keeps
one `PreparedScenario` per scenario for its whole life.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import shapely

from ..scenario.model import Scenario
from ..sim.ego import EgoParams
from ..sim.geometry import box_corners, wrap_angle
from ..sim.metadrive_ego import load_fit
from ..sim.sensors import SideDetector
from ..sim.traffic import LoggedObjects, ReactivePlan, reactive_plans
from .config import DrivingConfig
from .lines import ContinuousLines, continuous_line_segments
from .metadrive_obs import MetaDriveObservation, metadrive_trajectory
from .reference import ReferencePath

if TYPE_CHECKING:  # the network stage is imported only when a scenario is converted
    from ..net import ConvertedScenario

MIN_ROUTE_M = 1.0
"""A logged ego path shorter than this is a parked ego (its reference is a stub along its heading)."""
LOGGED_DRIVE_MARGIN_M = 0.1
"""The logged drive's footprints are grown by this, so that a replayed box's corners (on its outline) are inside."""


@dataclass
class PreparedScenario:
    """A scenario made ready for episodes once per worker: converted network, arrays, indexes."""

    scenario: Scenario
    converted: ConvertedScenario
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
    continuous_lines: ContinuousLines
    """Solid road lines and road edges (the `metadrive` rules' line test)."""
    metadrive_observation: MetaDriveObservation | None = None
    """MetaDrive's 161-value observation (route, checkpoints, line index), built when `config.observation ==
    "metadrive"`."""
    logged_drive: shapely.Geometry | None = None
    """The ego's own logged footprints (a prepared shapely geometry, grown by `LOGGED_DRIVE_MARGIN_M`), road
    for the out-of-road test under `config.logged_drive_is_road`; None when off."""

    def outside_road(self, corners: np.ndarray) -> np.ndarray:
        """Which of `corners` (N, 2) lie off road: outside the drivable area and outside the logged drive."""
        out = ~self.converted.drivable.contains(corners)
        if self.logged_drive is not None and out.any():
            out[out] = ~shapely.contains_xy(self.logged_drive, corners[out, 0], corners[out, 1])
        return out

    @property
    def ego_radius_m(self) -> float:
        return 0.5 * math.hypot(self.ego_params.length_m, self.ego_params.width_m)

    @property
    def parked(self) -> bool:
        """The logged ego barely moves: route completion is then the share of its logged time elapsed."""
        return self.reference.length_m < MIN_ROUTE_M


def ego_log(scenario: Scenario) -> tuple[np.ndarray, int]:
    """The ego's (T_e, 4) x, y, heading, speed from its first to its last valid step, gaps interpolated,
    and that first step."""
    ego = scenario.ego
    valid = np.flatnonzero(ego.valid & np.isfinite(ego.x) & np.isfinite(ego.y))
    if len(valid) == 0:
        raise ValueError(f"{scenario.source_path or scenario.scenario_id}: tracks[{ego.id}]: ego has no valid step")
    first, last = int(valid[0]), int(valid[-1])
    steps = np.arange(first, last + 1)
    ok = ego.valid[steps]
    log = np.stack([np.interp(steps, steps[ok], a[steps][ok]) for a in (ego.x, ego.y)]
                   + [np.interp(steps, steps[ok], np.unwrap(ego.heading[steps][ok])),
                      np.interp(steps, steps[ok], ego.speed[steps][ok])], axis=1)
    log[:, 2] = wrap_angle(log[:, 2])
    return log, first


def reference_path(log: np.ndarray) -> ReferencePath:
    """The reference route: the logged ego path; a parked ego's is a stub (log jitter would give random headings)."""
    path = ReferencePath(log[:, :2], float(log[0, 2]))
    if path.length_m < MIN_ROUTE_M:
        path = ReferencePath(log[:1, :2], float(log[0, 2]))
    return path


def ego_params(config: DrivingConfig, length_m: float, width_m: float) -> EgoParams:
    """The ego's limits and footprint: the logged ego's size for the bicycle; MetaDrive's `DefaultVehicle`
    (4.515 x 1.852 m, whatever the log says) under `ego_model="metadrive"`, as MetaDrive drives it."""
    if config.ego_model == "metadrive":
        return load_fit().ego_params()
    return config.ego.sized(length_m, width_m)


def prepare_scenario(scenario: Scenario, cache_root: Path, config: DrivingConfig) -> PreparedScenario:
    """Convert (through the cache) and precompute what every episode of `scenario` reads."""
    from ..net import convert  # lazy: the network stage is only needed once per scenario

    converted = convert(scenario, cache_root)
    objects = LoggedObjects(scenario)
    log, first = ego_log(scenario)
    ego = scenario.ego
    params = ego_params(config, ego.mean_length_m(), ego.mean_width_m())
    lines = continuous_line_segments(scenario)
    md_obs = None
    if config.observation == "metadrive":  # the side detector sees the same lines the metadrive rules test
        md_obs = MetaDriveObservation(metadrive_trajectory(ego.xy[first:], log[:, :2]), lines,
                                      config.metadrive.max_lateral_dist_m, config.lidar, config.side_detector,
                                      tracks=[t for t in scenario.tracks if t.id != scenario.ego_id],
                                      logged_corners=objects.corners)
    return PreparedScenario(
        scenario=scenario, converted=converted, objects=objects, plans=reactive_plans(objects, converted.plans),
        reference=reference_path(log), ego_params=params,
        ego_log=log, first_step=first,
        side=SideDetector(np.asarray(converted.drivable.boundary_segments), config.side_detector),
        horizon_steps=math.ceil(config.horizon_factor * max(len(log) - 1, 1)),
        route_files=[str(converted.route_file)], ego_route_id=converted.ego_route_id or None,
        continuous_lines=ContinuousLines(lines), metadrive_observation=md_obs,
        logged_drive=logged_drive(log, params) if config.logged_drive_is_road else None,
    )


def logged_footprints(log: np.ndarray, params: EgoParams) -> np.ndarray:
    """(T_e, 4, 2) corners of the ego's footprint (the env's own size) at every logged pose of `ego_log`."""
    n = len(log)
    return box_corners(log[:, 0], log[:, 1], log[:, 2], np.full(n, params.length_m), np.full(n, params.width_m))


def logged_drive(log: np.ndarray, params: EgoParams) -> shapely.Geometry:
    """The union of the ego's logged footprints, grown by `LOGGED_DRIVE_MARGIN_M`, prepared for point tests:
    where this task's driver drove is road."""
    geom = shapely.union_all(shapely.polygons(logged_footprints(log, params))).buffer(LOGGED_DRIVE_MARGIN_M,
                                                                                      quad_segs=2)
    shapely.prepare(geom)
    return geom
