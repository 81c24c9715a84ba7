"""The metadrive task's per-step geometry as it was before the speed round (main b76d2cb), kept as the slow
reference: `srpl_sumo/env/lines.py`, `srpl_sumo/sim/sensors.py`, `ScenarioDrivingEnv._events` and the metadrive
observation's lidar were rewritten for speed (issue 25, speed target) and
tests/env/test_metadrive_speed.py compares their values with these copies along real drives.
Not imported by the package.
"""

from __future__ import annotations

import numpy as np
import shapely


class ReferenceContinuousLines:
    """`env.lines.ContinuousLines` at b76d2cb: an STR-tree of segments, shapely's `intersects`."""

    def __init__(self, segments: np.ndarray) -> None:
        self.segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        lines = shapely.linestrings(self.segments.reshape(-1, 2, 2)) if len(self.segments) else None
        self._tree = shapely.STRtree(lines) if lines is not None else None

    def touched_by(self, box: np.ndarray) -> bool:
        if self._tree is None:
            return False
        return len(self._tree.query(shapely.polygons(box), predicate="intersects")) > 0


def reference_events(env, state, frame, sim_error):
    """`ScenarioDrivingEnv._events` at b76d2cb (numpy `box_corners` for the ego box)."""
    from srpl_sumo.env.driving_env import _NO_KINDS, _crashes
    from srpl_sumo.env.episode import StepEvents
    from srpl_sumo.sim.geometry import box_circles, box_corners
    from srpl_sumo.utils.geometry import wrap_scalar

    prep, ep = env.prep, env.ep
    s_prev = ep.s_m
    ep.s_m, ep.lat_m, ep.ref_heading = prep.reference.project(state.x, state.y, s_prev)
    ep.s_max_m = max(ep.s_max_m, ep.s_m)
    ego_box = box_corners(state.x, state.y, state.heading, prep.ego_params.length_m, prep.ego_params.width_m)[0]
    circles = box_circles(frame.corners)
    hit = _crashes(ego_box, frame.corners, circles, prep.ego_radius_m)
    outside = int((~prep.converted.drivable.contains(ego_box)).sum())
    progress, lateral, on_line = env.rules.measure(prep, ep, state.x, state.y, s_prev, ego_box)
    crash = bool(hit.any())
    return StepEvents(progress_m=progress, heading_error_rad=wrap_scalar(state.heading - ep.ref_heading),
                      lateral_m=lateral, crash=crash, hit=hit,
                      out_of_road=outside >= env.config.out_of_road_corners, on_line=on_line,
                      route_completion=env.route_completion, sim_error=sim_error, heading_rad=state.heading,
                      speed_mps=state.speed_mps, steering=ep.steering_cmd,
                      hit_kinds=frame.kind[hit] if crash else _NO_KINDS, circles=circles)


def reference_lidar_replayed(md, x: float, y: float, heading: float, rows: np.ndarray, log_step: int) -> np.ndarray:
    """`MetaDriveObservation._lidar_replayed` at b76d2cb: every row gathered, every pedestrian cast against."""
    import math

    from srpl_sumo.env.metadrive_obs import PEDESTRIAN_RADIUS_M, circle_ranges

    if len(rows) == 0:
        return md._empty_lidar
    corners, centres, radii = md.replay_table()
    keep = rows[md._keep[rows]]
    out = md.lidar.scan(x, y, heading, corners[keep, log_step], (centres[keep, log_step], radii[keep, log_step]))
    ped = rows[md._pedestrian[rows]]
    if len(ped):
        ch, sh = math.cos(heading), math.sin(heading)
        dirs = np.stack([md._beam_cos * ch - md._beam_sin * sh, md._beam_sin * ch + md._beam_cos * sh], axis=1)
        out = np.minimum(out, circle_ranges(x, y, dirs, centres[ped, log_step], PEDESTRIAN_RADIUS_M,
                                            md._lidar_range_m))
    return out / md._lidar_range_m


def reference_navigation(md, obs: np.ndarray, x: float, y: float, heading: float, long_m: float,
                         lat_m: float) -> None:
    """`MetaDriveObservation._navigation` at b76d2cb: checkpoint indices clipped with numpy each step."""
    import math

    from srpl_sumo.env.metadrive_obs import DISCRETE_LEN_M, NAVI_POINT_DIST_M, NUM_WAY_POINT

    ck = md.checkpoints
    nxt = min(max(int(long_m / DISCRETE_LEN_M) + 1, 0), len(ck) - 1)
    idx = np.minimum(np.arange(nxt + 1, nxt + NUM_WAY_POINT), len(ck) - 1)
    d = ck[idx] - (x, y)
    norm = np.hypot(d[:, 0], d[:, 1])
    d = d * np.where(norm > NAVI_POINT_DIST_M, NAVI_POINT_DIST_M / np.maximum(norm, 1e-12), 1.0)[:, None]
    forward = d[:, 0] * math.cos(heading) + d[:, 1] * math.sin(heading)
    value = (forward / NAVI_POINT_DIST_M + 1.0) / 2.0
    obs[19:37:2] = value
    obs[20:37:2] = value
    obs[37] = (lat_m / md.max_lateral_dist_m + 1.0) / 2.0
    rel = md.route.heading_at(long_m) - heading
    obs[38] = (math.atan2(math.sin(rel), math.cos(rel)) / math.pi + 1.0) / 2.0
    obs[39:41] = 0.0
