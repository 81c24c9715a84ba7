"""MetaDrive 0.4.3 ScenarioEnv's default observation (`LidarStateObservation`, 161 values in [0, 1]).

Computed from this project's geometry: the side detector casts against solid road lines and road edges
(`env.lines`, broken lines are not hit), the lidar against object boxes (never map geometry), navigation
against the logged ego path cut into segments the way MetaDrive's `InterpolatingLine` cuts it. The layout,
each entry's MetaDrive source and what differs: docs/metadrive_observation.md.

MetaDrive's encodings are kept where they change values: both slots of a navigation checkpoint hold its
forward projection (`TrajectoryNavigation.update_localization` assigns one value to a two-slot slice),
the yaw rate is unsigned, the steering entry divides the normalised steering by 60, the route is cut as
`parse_full_trajectory` cuts it, and the lidar meets the bodies MetaDrive spawns: traffic vehicles at the
size of their class (by logged length at spawn), pedestrians as 0.35 m cylinders, cyclists as 0.4 x 1.75 m
boxes (the frame's `rows` say which track each box is).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from ..scenario.model import ObjectType, Track
from ..sim.sensors import Lidar, RangeSensorConfig
from ..sim.traffic import KIND_VEHICLE
from .lines import LineBodyDetector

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
"""(logged length up to, length, width) of MetaDrive's S, M, L and XL vehicles
(`manager/scenario_traffic_manager.py: get_vehicle_type`, `component/vehicle/vehicle_type.py`): replayed traffic
vehicles take their class's size."""
PEDESTRIAN_RADIUS_M = 0.35
"""`Pedestrian.RADIUS`: a replayed pedestrian is a 0.35 m cylinder whatever its logged box
(`component/traffic_participants/pedestrian.py`)."""
CYCLIST_SIZE_M = (0.4, 1.75)
"""A replayed cyclist's box whatever its logged size: (along its heading, across). MetaDrive's `Cyclist` body is
`BulletBoxShape((DEFAULT_WIDTH / 2, DEFAULT_LENGTH / 2, ...))`, 0.4 m on the local x axis and 1.75 m on y, but
unlike `BaseVehicle.set_heading_theta` (which turns by -90 degrees so that local y points ahead) a traffic
participant's heading turns local x ahead: the 1.75 m side lies across the cyclist's heading (the check against
MetaDrive's beams: docs/metadrive_observation.md)."""


SIMPLIFY_M = 0.005
"""Line chains are simplified to within this before the side detector casts against them (MetaDrive's pieces are
2 m chords: this joins the collinear ones; the ray cost grows with the segment count). Well under the 0.0375 m
half width of the line bodies, which grazing rays see."""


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


TRAJECTORY_JUMP_M = 100.0  # parse_full_trajectory cuts the ego's positions at the first step-to-step jump over this


def metadrive_trajectory(xy: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """The ego path as MetaDrive's `parse_full_trajectory` takes it: every stored position (valid or not) up to,
    and without, the first one followed by a jump over 100 m (an ego that turns invalid at the end of a WOMD log
    jumps to (0, 0): its last valid position is dropped). `fallback` (the logged path) where that leaves fewer
    than 2 points or a non-finite one."""
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    step = np.hypot(*(pts[1:] - pts[:-1]).T)
    jump = np.flatnonzero(step > TRAJECTORY_JUMP_M)
    cut = pts[: jump[0]] if len(jump) else pts
    return cut if len(cut) >= 2 and np.isfinite(cut).all() else np.asarray(fallback, dtype=np.float64)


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
        self._acc_list, self.heading_list = self.acc.tolist(), self.heading.tolist()
        self._acc_slack = (self.acc + 0.1).tolist()  # plain lists: bisect beats numpy on one value
        self._last = len(self.acc) - 1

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
        return self.heading_list[min(bisect.bisect_right(self._acc_list, long_m), self._last)]

    def segment_at(self, long_m: float) -> int:
        """`InterpolatingLine.segment`: the first segment with accumulated length + 0.1 >= `long_m`, else the last."""
        return min(bisect.bisect_left(self._acc_slack, long_m), self._last)

    def position(self, long_m: float) -> np.ndarray:
        """`InterpolatingLine.get_point` on the centre line (extrapolates a little past a segment's end)."""
        k = self.segment_at(long_m)
        return self.start[k] + (long_m - self.acc[k] + self.seg_len[k]) * self.dir[k]

    def checkpoints(self) -> np.ndarray:
        """`TrajectoryNavigation.discretize_reference_trajectory`: every 2 m from 0, then the end."""
        pts = [self.position(i * DISCRETE_LEN_M) for i in range(int(self.length_m / DISCRETE_LEN_M))]
        return np.asarray(pts + [self.position(self.length_m)])


_CLASS_UP_TO = np.array([v[0] for v in VEHICLE_CLASSES])
_CLASS_LENGTH = np.array([v[1] for v in VEHICLE_CLASSES])
_CLASS_WIDTH = np.array([v[2] for v in VEHICLE_CLASSES])
_SIGN_A = np.array([-1.0, 1.0, 1.0, -1.0])[None, :, None]  # corner k = centre + s_a a / 2 + s_b b / 2, with
_SIGN_B = np.array([-1.0, -1.0, 1.0, 1.0])[None, :, None]  # a = c1 - c0 and b = c2 - c1 (consecutive corners)


def _scaled(c: np.ndarray, new_len: np.ndarray, new_wid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boxes (n, 4, 2) resized about their centres to `new_len` x `new_wid` (the longer side takes the length):
    corners, centres, circumradii."""
    centre = 0.5 * (c[:, 0] + c[:, 2])
    a, b = c[:, 1] - c[:, 0], c[:, 2] - c[:, 1]
    la, lb = np.sqrt(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1]), np.sqrt(b[:, 0] * b[:, 0] + b[:, 1] * b[:, 1])
    a_long = la >= lb
    half_a = a * (0.5 * np.where(a_long, new_len, new_wid) / np.maximum(la, 1e-9))[:, None]
    half_b = b * (0.5 * np.where(a_long, new_wid, new_len) / np.maximum(lb, 1e-9))[:, None]
    corners = centre[:, None, :] + _SIGN_A * half_a[:, None, :] + _SIGN_B * half_b[:, None, :]
    return corners, centre, 0.5 * np.sqrt(new_len * new_len + new_wid * new_wid)


def _vehicle_class(c: np.ndarray) -> np.ndarray:
    """Index into VEHICLE_CLASSES of each box (n, 4, 2) by its longer side."""
    a, b = c[:, 1] - c[:, 0], c[:, 2] - c[:, 1]
    length = np.sqrt(np.maximum(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1], b[:, 0] * b[:, 0] + b[:, 1] * b[:, 1]))
    return np.searchsorted(_CLASS_UP_TO, length, side="left")


def _resized(c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vehicle boxes (n, 4, 2) at their MetaDrive class's size about their centres: corners, centres, radii."""
    cls = _vehicle_class(c)
    return _scaled(c, _CLASS_LENGTH[cls], _CLASS_WIDTH[cls])


@dataclass(frozen=True)
class MetaDriveBodies:
    """Per track (a `LoggedObjects` row): the footprint MetaDrive's lidar meets. A vehicle's class is fixed when
    MetaDrive spawns it (`spawn_vehicle`: the logged length at that step), so it is computed once here."""

    resize: np.ndarray
    """(K,) bool: the box is resized about its centre to `length_m` x `width_m` (vehicles, cyclists)."""
    length_m: np.ndarray
    width_m: np.ndarray
    pedestrian: np.ndarray
    """(K,) bool: a `PEDESTRIAN_RADIUS_M` cylinder instead of the box."""


def metadrive_bodies(tracks: Sequence[Track]) -> MetaDriveBodies:
    """The bodies of `tracks`, in the order given (`LoggedObjects` rows: the non-ego tracks in scenario order);
    cones, barriers and other objects keep their logged box (the data model has no finer type than OTHER)."""
    k = len(tracks)
    resize, pedestrian = np.zeros(k, bool), np.zeros(k, bool)
    length, width = np.zeros(k), np.zeros(k)
    for i, t in enumerate(tracks):  # once per scenario
        if t.object_type is ObjectType.VEHICLE:
            valid = np.flatnonzero(t.valid)
            logged = float(np.nan_to_num(t.length[valid[0]])) if len(valid) else 0.0
            cls = int(np.searchsorted(_CLASS_UP_TO, logged, side="left"))
            resize[i], length[i], width[i] = True, _CLASS_LENGTH[cls], _CLASS_WIDTH[cls]
        elif t.object_type is ObjectType.CYCLIST:
            resize[i], (length[i], width[i]) = True, CYCLIST_SIZE_M
        elif t.object_type is ObjectType.PEDESTRIAN:
            pedestrian[i] = True
    return MetaDriveBodies(resize, length, width, pedestrian)


def circle_ranges(x: float, y: float, directions: np.ndarray, centres: np.ndarray, radius_m: float,
                  range_m: float) -> np.ndarray:
    """Distance along each beam (`directions` (B, 2) unit vectors) from (x, y) to the nearest of the circles,
    `range_m` where none is met; a circle around the origin is not seen from inside (as Bullet's ray test)."""
    rel = centres - (x, y)
    proj = directions @ rel.T  # (B, n)
    perp2 = (rel * rel).sum(axis=1)[None, :] - proj * proj
    inside = radius_m * radius_m - perp2
    t = proj - np.sqrt(np.maximum(inside, 0.0))
    hit = (inside >= 0.0) & (t >= 0.0)
    return np.minimum(np.where(hit, t, range_m).min(axis=1, initial=range_m), range_m)


def in_range(x: float, y: float, centres: np.ndarray, radius_m: float, range_m: float) -> np.ndarray:
    """Which circles a beam of `range_m` from (x, y) can meet: a farther one reads `range_m` on every beam. When
    some can, `circle_ranges` gets all of them (the matrix product's rounding depends on its shape)."""
    dx, dy = centres[:, 0] - x, centres[:, 1] - y
    reach = range_m + radius_m + 1e-6
    return dx * dx + dy * dy <= reach * reach


def metadrive_vehicle_boxes(corners: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """Vehicle boxes resized to their MetaDrive class (by logged length), other boxes as they are."""
    out = np.array(corners, dtype=np.float64).reshape(-1, 4, 2)
    veh = np.asarray(kind) == KIND_VEHICLE
    if veh.any():
        out[veh] = _resized(out[veh])[0]
    return out


class MetaDriveObservation:
    """The 161-value observation of one scenario: route, checkpoints and line index built once, then per step.

    Per step: vehicles resized in one pass (no per-box work), and the lidar given their circles."""

    def __init__(self, route_xy: np.ndarray, line_segments: np.ndarray, max_lateral_dist_m: float = 4.0,
                 lidar: RangeSensorConfig | None = None, side_detector: RangeSensorConfig | None = None,
                 metadrive_vehicle_sizes: bool = True, tracks: Sequence[Track] | None = None,
                 logged_corners: np.ndarray | None = None) -> None:
        self.route = MetaDriveRoute(route_xy)
        self.checkpoints = self.route.checkpoints()
        self._checkpoints_padded = np.vstack([self.checkpoints, np.repeat(self.checkpoints[-1:], NUM_WAY_POINT, 0)])
        self.max_lateral_dist_m = float(max_lateral_dist_m)
        self.lidar = Lidar(lidar or RangeSensorConfig(120, 50.0))
        self.side = LineBodyDetector(simplify_segments(line_segments), side_detector or RangeSensorConfig(12, 50.0))
        self.metadrive_vehicle_sizes = metadrive_vehicle_sizes
        self._empty_lidar = np.ones(self.lidar.config.num_beams)
        self._lidar_range_m = self.lidar.config.range_m
        angles = self.lidar.config.beam_angles_rad
        self._beam_cos, self._beam_sin = np.cos(angles), np.sin(angles)
        self.bodies = None if tracks is None else metadrive_bodies(tracks)
        """Per `LoggedObjects` row, the body MetaDrive gives it; None: vehicles by the frame's kind only."""
        self._logged_corners = logged_corners  # (K, T, 4, 2) `LoggedObjects.corners`, for the replay table
        self._table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._keep = self._pedestrian = None
        if self.bodies is not None and logged_corners is not None and metadrive_vehicle_sizes:
            self._table = ()  # built on first use: a reactive-traffic env never needs it
            self._keep = ~self.bodies.pedestrian
            self._pedestrian = self.bodies.pedestrian

    def observe(self, x: float, y: float, heading: float, speed_mps: float, steering: float,
                last_action: tuple[float, float], prev_heading: float, corners: np.ndarray,
                kind: np.ndarray, rows: np.ndarray | None = None, log_step: int | None = None) -> np.ndarray:
        """The (161,) float32 observation at the ego pose, as `LidarStateObservation.observe` orders it.
        `rows`: each box's `LoggedObjects` row (`ObjectFrame.rows`), for the bodies of pedestrians and cyclists.
        `log_step`: the log step, given only when every box is the logged one of its row at that step (replayed
        traffic): the bodies then come from a table built once per scenario (`replay_table`)."""
        obs = np.empty(OBS_DIM)
        # MetaDrive's SideDetector starts at 90 degrees (ray 0 points left), counter-clockwise
        obs[SIDE] = self.side.scan(x, y, heading + 0.5 * math.pi) / self.side.config.range_m
        route = self.route
        long_m, lat_m = route.local_coordinates(x, y)
        seg_heading = route.heading_list[route.segment_at(long_m)]
        obs[12] = 0.5 + 0.5 * math.sin(seg_heading - heading)  # heading_diff: cos to the lane's right normal
        obs[13] = (speed_mps * 3.6 + 1.0) / (MAX_SPEED_KMH + 1.0)
        obs[14] = (steering / MAX_STEERING + 1.0) / 2.0
        obs[15] = (last_action[0] + 1.0) / 2.0
        obs[16] = (last_action[1] + 1.0) / 2.0
        obs[17] = math.acos(min(max(math.cos(heading - prev_heading), 0.0), 1.0)) / YAW_DT_S
        obs[18] = (lat_m * 2.0 / MAX_LANE_WIDTH_M + 1.0) / 2.0
        self._navigation(obs, x, y, heading, long_m, lat_m)
        if log_step is not None and rows is not None and self._table is not None:
            obs[LIDAR] = self._lidar_replayed(x, y, heading, rows, log_step)
        else:
            obs[LIDAR] = self._lidar(x, y, heading, corners, kind, rows)
        np.clip(obs, 0.0, 1.0, out=obs)
        return obs.astype(np.float32)

    def _lidar(self, x: float, y: float, heading: float, corners: np.ndarray, kind: np.ndarray,
               rows: np.ndarray | None) -> np.ndarray:
        """Lidar distances / range against the bodies MetaDrive gives the objects: vehicles at their class's size,
        cyclists 0.4 x 1.75 m boxes (`CYCLIST_SIZE_M`), pedestrians 0.35 m circles, the rest as logged.
        Without `rows` (or tracks) only vehicles, by the frame's kind and each box's length."""
        c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
        if len(c) == 0:
            return self._empty_lidar
        if not self.metadrive_vehicle_sizes:
            return self.lidar.scan(x, y, heading, c) / self._lidar_range_m
        centre = 0.5 * (c[:, 0] + c[:, 2])
        d = c[:, 0] - centre
        radius = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        ped = None
        if rows is not None and self.bodies is not None:
            bodies = self.bodies
            idx = np.flatnonzero(bodies.resize[rows])
            new_len, new_wid = bodies.length_m[rows[idx]], bodies.width_m[rows[idx]]
            if bodies.pedestrian.any():
                ped = bodies.pedestrian[rows]
        else:
            idx = np.flatnonzero(np.asarray(kind) == KIND_VEHICLE)
            cls = _vehicle_class(c[idx])
            new_len, new_wid = _CLASS_LENGTH[cls], _CLASS_WIDTH[cls]
        if len(idx):
            c = c.copy()
            c[idx], centre[idx], radius[idx] = _scaled(c[idx], new_len, new_wid)
        if ped is None or not ped.any():
            out = self.lidar.scan(x, y, heading, c, (centre, radius))
        else:
            keep = ~ped
            out = self.lidar.scan(x, y, heading, c[keep], (centre[keep], radius[keep]))
        if ped is not None and ped.any():
            people = centre[ped]
            if in_range(x, y, people, PEDESTRIAN_RADIUS_M, self._lidar_range_m).any():  # all of them: same values
                out = np.minimum(out, circle_ranges(x, y, self._beam_directions(heading), people,
                                                    PEDESTRIAN_RADIUS_M, self._lidar_range_m))
        return out / self._lidar_range_m

    def replay_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every logged box (K, T) at its MetaDrive body: corners (K, T, 4, 2), centres (K, T, 2), circumradii
        (K, T), computed once (the replayed boxes are the logged ones: no per-step resizing)."""
        if not self._table:
            c = np.asarray(self._logged_corners, dtype=np.float64)
            k, steps = c.shape[:2]
            flat = c.reshape(-1, 4, 2).copy()
            centre = 0.5 * (flat[:, 0] + flat[:, 2])
            d = flat[:, 0] - centre
            radius = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
            idx = np.flatnonzero(np.repeat(self.bodies.resize, steps))
            track = idx // max(steps, 1)
            flat[idx], centre[idx], radius[idx] = _scaled(flat[idx], self.bodies.length_m[track],
                                                          self.bodies.width_m[track])
            self._table = (flat.reshape(k, steps, 4, 2), centre.reshape(k, steps, 2), radius.reshape(k, steps))
        return self._table

    def _lidar_replayed(self, x: float, y: float, heading: float, rows: np.ndarray, log_step: int) -> np.ndarray:
        """`_lidar` for replayed traffic: the bodies looked up in `replay_table` (same values, fewer operations)."""
        if len(rows) == 0:
            return self._empty_lidar
        corners, centres, radii = self.replay_table()
        keep = rows[self._keep[rows]]
        near_c, near_r = centres[keep, log_step], radii[keep, log_step]
        near = in_range(x, y, near_c, near_r, self._lidar_range_m)
        if not near.all():  # gather only the boxes in range (the lidar's own cull, done before the gather)
            keep, near_c, near_r = keep[near], near_c[near], near_r[near]
        out = self.lidar.scan(x, y, heading, corners[keep, log_step], (near_c, near_r))
        ped = rows[self._pedestrian[rows]]
        if len(ped):
            people = centres[ped, log_step]
            if in_range(x, y, people, PEDESTRIAN_RADIUS_M, self._lidar_range_m).any():  # all of them: same values
                out = np.minimum(out, circle_ranges(x, y, self._beam_directions(heading), people,
                                                    PEDESTRIAN_RADIUS_M, self._lidar_range_m))
        return out / self._lidar_range_m

    def _beam_directions(self, heading: float) -> np.ndarray:
        """(B, 2) unit vectors of the lidar beams at the ego heading."""
        ch, sh = math.cos(heading), math.sin(heading)
        return np.stack([self._beam_cos * ch - self._beam_sin * sh, self._beam_sin * ch + self._beam_cos * sh], axis=1)

    def _navigation(self, obs: np.ndarray, x: float, y: float, heading: float, long_m: float, lat_m: float) -> None:
        """`TrajectoryNavigation.update_localization`: 9 checkpoints (both slots the forward projection), lateral,
        heading to the route, two zeros."""
        ck = self.checkpoints
        nxt = min(max(int(long_m / DISCRETE_LEN_M) + 1, 0), len(ck) - 1)
        d = self._checkpoints_padded[nxt + 1:nxt + NUM_WAY_POINT] - (x, y)  # the last repeated past the end
        norm = np.hypot(d[:, 0], d[:, 1])
        d = d * np.where(norm > NAVI_POINT_DIST_M, NAVI_POINT_DIST_M / np.maximum(norm, 1e-12), 1.0)[:, None]
        forward = d[:, 0] * math.cos(heading) + d[:, 1] * math.sin(heading)
        value = (forward / NAVI_POINT_DIST_M + 1.0) / 2.0
        obs[19:37:2] = value
        obs[20:37:2] = value
        obs[37] = (lat_m / self.max_lateral_dist_m + 1.0) / 2.0
        rel = self.route.heading_at(long_m) - heading
        obs[38] = (math.atan2(math.sin(rel), math.cos(rel)) / math.pi + 1.0) / 2.0
        obs[39:41] = 0.0
