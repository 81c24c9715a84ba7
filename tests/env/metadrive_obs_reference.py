"""The metadrive observation as first written (srpl_sumo/env/metadrive_obs.py at main 5efdcba), kept as the
slow reference: the module was rewritten for speed (issue 25, second round) and tests/env/test_metadrive_obs.py
compares its values against this copy along real drives. Not imported by the package.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from srpl_sumo.sim.geometry import box_circles
from srpl_sumo.sim.sensors import Lidar, RangeSensorConfig, SideDetector
from srpl_sumo.sim.traffic import KIND_VEHICLE

OBS_DIM = 161
SIDE = slice(0, 12)
EGO_STATE = slice(12, 19)
NAVIGATION = slice(19, 41)
LIDAR = slice(41, 161)
BLOCKS = {"side_detector": SIDE, "ego_state": EGO_STATE, "navigation": NAVIGATION, "lidar": LIDAR}
"""The four blocks the agreement check reports (`benchmarks/peers/md_observation.py`)."""

DISCRETE_LEN_M = 2.0  # TrajectoryNavigation.DISCRETE_LEN: checkpoint spacing along the route
NUM_WAY_POINT = 10  # TrajectoryNavigation.NUM_WAY_POINT: checkpoints taken; the first is skipped
NAVI_POINT_DIST_M = 30.0  # TrajectoryNavigation.NAVI_POINT_DIST: checkpoint vectors capped and scaled by this
MAX_LANE_WIDTH_M = 4.5  # BaseMap.MAX_LANE_WIDTH: scale of the lateral entry of the ego state
MAX_SPEED_KMH = 80.0  # vehicle_config max_speed_km_h
MAX_STEERING = 60.0  # BaseVehicle.MAX_STEERING: the normalised steering is divided by this (a MetaDrive quirk)
YAW_DT_S = 0.1  # StateObservation.vehicle_state divides the heading change by 0.1
MERGE_M = 1.0  # InterpolatingLine._get_properties joins points until they are more than 1 m apart
VEHICLE_CLASSES = ((4.0, 4.3, 1.7), (5.2, 4.6, 1.85), (6.2, 4.87, 2.046), (math.inf, 5.74, 2.3))
"""(logged length up to, length, width) of MetaDrive's S, M, L and XL vehicles (`manager/scenario_traffic_manager.py:
get_vehicle_type`, `component/vehicle/vehicle_type.py`): replayed traffic vehicles take their class's size."""


SIMPLIFY_M = 0.05
"""Line chains are simplified to within this before the side detector casts against them (a 0.001 change of an
entry at most; WOMD lines come sampled every ~0.5 m, and the ray cost grows with the segment count)."""


def simplify_segments(segments: np.ndarray, tolerance_m: float = SIMPLIFY_M) -> np.ndarray:
    """Segments (M, 4) rejoined into chains (one segment's end is the next one's start), each simplified
    (Douglas-Peucker, `tolerance_m`) and split again: fewer segments, the same lines within the tolerance."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if len(seg) < 2:
        return seg
    breaks = np.flatnonzero(np.any(seg[1:, :2] != seg[:-1, 2:], axis=1)) + 1
    out = []
    for chain in np.split(seg, breaks):
        pts = np.vstack([chain[:, :2], chain[-1:, 2:]])
        simple = shapely.get_coordinates(shapely.simplify(shapely.linestrings(pts), tolerance_m))
        if len(simple) < 2:
            simple = pts[[0, -1]]
        out.append(np.hstack([simple[:-1], simple[1:]]))
    return np.vstack(out)


class MetaDriveRoute:
    """The logged ego path as MetaDrive's `PointLane` sees it: segments of > 1 m, lateral positive to the right."""

    def __init__(self, xy: np.ndarray) -> None:
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        starts, ends = [], []
        i = 0
        while i < len(pts) - 1:  # once per scenario
            j = i + 1
            while j < len(pts) - 1 and math.hypot(*(pts[i] - pts[j])) <= MERGE_M:
                j += 1
            if math.hypot(*(pts[i] - pts[j])) >= 1e-6:
                starts.append(pts[i])
                ends.append(pts[j])
            i = j
        if not starts:  # a static path: MetaDrive's 0.1 m stub pointing east
            starts, ends = [pts[0]], [pts[0] + (0.1, 0.0)]
        self.start, self.end = np.asarray(starts), np.asarray(ends)
        d = self.end - self.start
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.dir = d / self.seg_len[:, None]
        self.right = np.stack([self.dir[:, 1], -self.dir[:, 0]], axis=1)
        self.heading = np.arctan2(d[:, 1], d[:, 0])
        self.acc = np.cumsum(self.seg_len)  # accumulated length at each segment's end
        self.length_m = float(self.acc[-1])

    def local_coordinates(self, x: float, y: float) -> tuple[float, float]:
        """(longitudinal, lateral) on the segment nearest the point (whole path, first of ties), unclamped."""
        rx, ry = x - self.start[:, 0], y - self.start[:, 1]
        t = np.clip((rx * self.dir[:, 0] + ry * self.dir[:, 1]) / self.seg_len, 0.0, 1.0) * self.seg_len
        dx, dy = rx - t * self.dir[:, 0], ry - t * self.dir[:, 1]
        k = int(np.argmin(dx * dx + dy * dy))
        along = rx[k] * self.dir[k, 0] + ry[k] * self.dir[k, 1]
        return float(self.acc[k] - self.seg_len[k] + along), float(rx[k] * self.right[k, 0] + ry[k] * self.right[k, 1])

    def heading_at(self, long_m: float) -> float:
        """`InterpolatingLine.get_heading_theta`: the first segment whose end lies beyond `long_m`, else the last."""
        k = min(int(np.searchsorted(self.acc, long_m, side="right")), len(self.acc) - 1)
        return float(self.heading[k])

    def segment_at(self, long_m: float) -> int:
        """`InterpolatingLine.segment`: the first segment with accumulated length + 0.1 >= `long_m`, else the last."""
        return min(int(np.searchsorted(self.acc + 0.1, long_m, side="left")), len(self.acc) - 1)

    def position(self, long_m: float) -> np.ndarray:
        """`InterpolatingLine.get_point` on the centre line (extrapolates a little past a segment's end)."""
        k = self.segment_at(long_m)
        return self.start[k] + (long_m - self.acc[k] + self.seg_len[k]) * self.dir[k]

    def checkpoints(self) -> np.ndarray:
        """`TrajectoryNavigation.discretize_reference_trajectory`: every 2 m from 0, then the end."""
        pts = [self.position(i * DISCRETE_LEN_M) for i in range(int(self.length_m / DISCRETE_LEN_M))]
        return np.asarray(pts + [self.position(self.length_m)])


def metadrive_vehicle_boxes(corners: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """Vehicle boxes resized to their MetaDrive class (by logged length), other boxes as they are."""
    out = np.array(corners, dtype=np.float64).reshape(-1, 4, 2)
    veh = np.flatnonzero(np.asarray(kind) == KIND_VEHICLE)
    if len(veh) == 0:
        return out
    c = out[veh]
    centre = c.mean(axis=1, keepdims=True)
    a, b = c[:, 1] - c[:, 0], c[:, 2] - c[:, 1]
    la, lb = np.hypot(a[:, 0], a[:, 1]), np.hypot(b[:, 0], b[:, 1])
    length = np.maximum(la, lb)
    cls = np.searchsorted(np.array([v[0] for v in VEHICLE_CLASSES]), length, side="left")
    new_len = np.array([v[1] for v in VEHICLE_CLASSES])[cls]
    new_wid = np.array([v[2] for v in VEHICLE_CLASSES])[cls]
    fa = np.where(la >= lb, new_len, new_wid) / np.maximum(la, 1e-9)
    fb = np.where(la >= lb, new_wid, new_len) / np.maximum(lb, 1e-9)
    ua, ub = a / np.maximum(la, 1e-9)[:, None], b / np.maximum(lb, 1e-9)[:, None]
    r = c - centre
    pa = (r * ua[:, None]).sum(-1, keepdims=True) * ua[:, None]
    pb = (r * ub[:, None]).sum(-1, keepdims=True) * ub[:, None]
    out[veh] = centre + pa * fa[:, None, None] + pb * fb[:, None, None]
    return out


class ReferenceObservation:
    """The 161-value observation of one scenario: route, checkpoints and line index built once, then per step."""

    def __init__(self, route_xy: np.ndarray, line_segments: np.ndarray, max_lateral_dist_m: float = 4.0,
                 lidar: RangeSensorConfig | None = None, side_detector: RangeSensorConfig | None = None,
                 metadrive_vehicle_sizes: bool = True) -> None:
        self.route = MetaDriveRoute(route_xy)
        self.checkpoints = self.route.checkpoints()
        self.max_lateral_dist_m = float(max_lateral_dist_m)
        self.lidar = Lidar(lidar or RangeSensorConfig(120, 50.0))
        self.side = SideDetector(simplify_segments(line_segments), side_detector or RangeSensorConfig(12, 50.0))
        self.metadrive_vehicle_sizes = metadrive_vehicle_sizes

    def observe(self, x: float, y: float, heading: float, speed_mps: float, steering: float,
                last_action: tuple[float, float], prev_heading: float, corners: np.ndarray,
                kind: np.ndarray) -> np.ndarray:
        """The (161,) float32 observation at the ego pose, as `LidarStateObservation.observe` orders it."""
        obs = np.zeros(OBS_DIM)
        # MetaDrive's SideDetector starts at 90 degrees (ray 0 points left), counter-clockwise
        obs[SIDE] = self.side.scan(x, y, heading + 0.5 * math.pi) / self.side.config.range_m
        route = self.route
        long_m, lat_m = route.local_coordinates(x, y)
        seg_heading = float(route.heading[route.segment_at(long_m)])
        obs[12] = 0.5 + 0.5 * math.sin(seg_heading - heading)  # heading_diff: cos to the lane's right normal
        obs[13] = (speed_mps * 3.6 + 1.0) / (MAX_SPEED_KMH + 1.0)
        obs[14] = (steering / MAX_STEERING + 1.0) / 2.0
        obs[15] = (last_action[0] + 1.0) / 2.0
        obs[16] = (last_action[1] + 1.0) / 2.0
        obs[17] = math.acos(min(max(math.cos(heading - prev_heading), 0.0), 1.0)) / YAW_DT_S
        obs[18] = (lat_m * 2.0 / MAX_LANE_WIDTH_M + 1.0) / 2.0
        self._navigation(obs, x, y, heading, long_m, lat_m)
        if len(corners):
            boxes = metadrive_vehicle_boxes(corners, kind) if self.metadrive_vehicle_sizes else corners
            ranges = self.lidar.scan(x, y, heading, boxes, box_circles(boxes))
        else:
            ranges = np.full(self.lidar.config.num_beams, self.lidar.config.range_m)
        obs[LIDAR] = ranges / self.lidar.config.range_m
        np.clip(obs, 0.0, 1.0, out=obs)
        return obs.astype(np.float32)

    def _navigation(self, obs: np.ndarray, x: float, y: float, heading: float, long_m: float, lat_m: float) -> None:
        """`TrajectoryNavigation.update_localization`: 9 checkpoints (both slots the forward projection), lateral,
        heading to the route, two zeros."""
        ck = self.checkpoints
        nxt = min(max(int(long_m / DISCRETE_LEN_M) + 1, 0), len(ck) - 1)
        idx = np.minimum(np.arange(nxt + 1, nxt + NUM_WAY_POINT), len(ck) - 1)
        d = ck[idx] - (x, y)
        norm = np.hypot(d[:, 0], d[:, 1])
        d = d * np.where(norm > NAVI_POINT_DIST_M, NAVI_POINT_DIST_M / np.maximum(norm, 1e-12), 1.0)[:, None]
        forward = d[:, 0] * math.cos(heading) + d[:, 1] * math.sin(heading)
        value = (forward / NAVI_POINT_DIST_M + 1.0) / 2.0
        obs[19:37:2] = value
        obs[20:37:2] = value
        obs[37] = (lat_m / self.max_lateral_dist_m + 1.0) / 2.0
        rel = self.route.heading_at(long_m) - heading
        obs[38] = (math.atan2(math.sin(rel), math.cos(rel)) / math.pi + 1.0) / 2.0
