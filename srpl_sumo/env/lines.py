"""Continuous lines the ego must not touch under MetaDrive's rules: solid road lines and road edges.

MetaDrive builds every ScenarioNet road line that is not broken (solid, passing double yellow, unknown)
and every road edge as a continuous line body, and flags a vehicle whose chassis touches one
(`component/scenario_block/scenario_block.py:ScenarioBlock._construct_continuous_line`,
`type.py:MetaDriveType.is_broken_line`); its side detector sees the same bodies. Here the same lines are
segments and the chassis is the ego's footprint box. The segments are the bodies MetaDrive builds, not the
logged polylines: a line longer than 4 m is resampled every 2 m from its start and loses what is left after
the last whole 2 m (`utils/math.py:resample_polyline`), and a piece whose middle lies outside the 512 m
square around the ego's first position is not built (`_construct_lane_line_segment`,
`TerrainProperty.point_in_map`). Logged lines end where a lane ends, often just ahead of the ego: the last
metre or so of a line that MetaDrive never built was a wall to this side detector (docs/metadrive_observation.md,
"Line bodies").
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from ..scenario.model import Scenario
from ..sim.geometry import ray_distances
from ..sim.sensors import BoundaryIndex, RangeSensorConfig, SideDetector

RESAMPLE_M = 2.0  # ScenarioBlock.create_in_world: interval = 2
LINE_HALF_WIDTH_M = 0.0375
"""Half the width of a line body: `BaseBlock._construct_lane_line_segment` builds each piece as a box of half
extent `LANE_LINE_WIDTH / 4` (0.15 / 4 m) across it. Side detector rays meet its side, not its middle (at a
grazing angle metres apart), and a chassis touches it 0.0375 m before it reaches the middle."""
MAP_REGION_M = 512.0  # TerrainProperty.map_region_size: pieces are built inside this square around the origin


def metadrive_polyline(points: np.ndarray) -> np.ndarray:
    """The points MetaDrive builds a line from: resampled every 2 m from its start (the tail after the last
    whole 2 m dropped) when it is longer than 4 m, else as logged."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    if arc[-1] <= 2 * RESAMPLE_M:
        return pts
    at = np.arange(0.0, arc[-1], RESAMPLE_M)
    return np.column_stack([np.interp(at, arc, pts[:, 0]), np.interp(at, arc, pts[:, 1])])


def metadrive_origin(scenario: Scenario) -> np.ndarray:
    """MetaDrive's map origin in the data's frame: the ego's position at step 0
    (`ScenarioDescription.centralize_to_ego_car_initial_position`). An ego first logged later has a masked
    placeholder there, which would put every line outside the built square: its first logged position
    stands in (where this env starts the episode)."""
    ego = scenario.ego
    logged = np.flatnonzero(ego.valid)
    i = int(logged[0]) if len(logged) else 0
    xy = np.array([ego.x[i], ego.y[i]], dtype=np.float64)
    return xy if np.isfinite(xy).all() and abs(xy.sum()) >= 1e-3 else np.zeros(2)


def continuous_line_segments(scenario: Scenario) -> np.ndarray:
    """(M, 4) float64 [x0, y0, x1, y1]: the continuous line pieces MetaDrive builds from the scenario's
    non-broken road lines and all road edges (module docstring)."""
    lines = [p.points for p in scenario.map.road_lines if "BROKEN" not in p.kind.upper()]
    lines += [p.points for p in scenario.map.road_edges]
    segs = []
    for line in lines:
        pts = np.asarray(line, dtype=np.float64).reshape(-1, 2)
        if len(pts) > 1 and np.isfinite(pts).all():
            pts = metadrive_polyline(pts)
            segs.append(np.hstack([pts[:-1], pts[1:]]))
    out = np.vstack(segs) if segs else np.zeros((0, 4))
    middle = 0.5 * (out[:, :2] + out[:, 2:]) - metadrive_origin(scenario)
    half = 0.5 * MAP_REGION_M
    keep = (np.abs(middle) <= half).all(axis=1) & (np.hypot(*(out[:, 2:] - out[:, :2]).T) > 0)
    return out[keep]


def line_bodies(segments: np.ndarray, half_width_m: float = LINE_HALF_WIDTH_M) -> np.ndarray:
    """The edges of the boxes MetaDrive builds on the pieces (M, 4): both long sides of each, and the ends where a
    chain of pieces starts or stops. Where one piece ends at the next one's start, their ends lie inside each
    other's box but for a wedge of width about half_width x bend angle (0.004 m for 2 m pieces on a 20 m radius),
    so they are left out: the ray cost grows with the edge count."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    p0, p1 = seg[:, :2], seg[:, 2:]
    d = p1 - p0
    n = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    n *= half_width_m
    joined = np.zeros(len(seg), dtype=bool)  # piece i ends where piece i + 1 starts
    joined[:-1] = np.all(seg[1:, :2] == seg[:-1, 2:], axis=1)
    starts = np.concatenate([[True], ~joined[:-1]]) if len(seg) else joined
    return np.vstack([np.hstack([p0 + n, p1 + n]), np.hstack([p0 - n, p1 - n]),
                      np.hstack([p0 + n, p0 - n])[starts], np.hstack([p1 + n, p1 - n])[~joined]])


RAY_SKIN_M = 0.01
"""A Bullet ray test reports no hit on a box that the ray starts inside or within this of (panda3d's
`rayTestClosest` on a `BulletBoxShape`, docs/metadrive_observation.md "Line bodies")."""


NEAR_BODY_M = 0.2
"""A scan whose rays all meet their first line farther than this started clear of every body's skin."""


class LineBodyDetector(SideDetector):
    """MetaDrive's side detector against the line bodies built on `pieces` (M, 4): rays meet the bodies' sides, and
    a body the ray starts inside or within `RAY_SKIN_M` of is not seen."""

    def __init__(self, pieces: np.ndarray, config: RangeSensorConfig | None = None,
                 half_width_m: float = LINE_HALF_WIDTH_M) -> None:
        super().__init__(line_bodies(pieces, half_width_m), config)
        self.half_width_m = float(half_width_m)
        self.pieces = BoundaryIndex(pieces, self.config.range_m)

    def scan(self, x: float, y: float, heading: float) -> np.ndarray:
        out = super().scan(x, y, heading)
        if self.config.num_beams >= 4 and out.min() >= NEAR_BODY_M:
            return out  # no body within the skin: a ray at most 45 degrees off its normal would meet it within 0.11 m
        near = self.pieces.near(x, y)
        p0, d = near[:, :2], near[:, 2:] - near[:, :2]
        length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
        rx, ry = x - p0[:, 0], y - p0[:, 1]
        along = (rx * d[:, 0] + ry * d[:, 1]) / length
        across = (rx * d[:, 1] - ry * d[:, 0]) / length
        skin = RAY_SKIN_M
        inside = (along >= -skin) & (along <= length + skin) & (np.abs(across) <= self.half_width_m + skin)
        if not inside.any():
            return out
        return ray_distances(np.array([x, y]), self._angles + heading, line_bodies(near[~inside], self.half_width_m),
                             self.config.range_m)


def grown_box(box: np.ndarray, margin_m: float = LINE_HALF_WIDTH_M) -> np.ndarray:
    """A rectangle (4, 2), corners in order around it, grown by `margin_m` on every side: it meets a segment exactly
    when the rectangle meets the segment's body of half width `margin_m` (up to the body's rounded corners, never
    more than margin x (sqrt(2) - 1) out). Scalar arithmetic: the rules call it every step."""
    (x0, y0), (x1, y1), _, (x3, y3) = box.tolist()
    ax, ay = x0 - x1, y0 - y1  # corner 0 away from corner 1, and away from corner 3: the two axes
    cx, cy = x0 - x3, y0 - y3
    ka, kc = margin_m / max(math.hypot(ax, ay), 1e-12), margin_m / max(math.hypot(cx, cy), 1e-12)
    ax, ay, cx, cy = ax * ka, ay * ka, cx * kc, cy * kc
    return np.asarray(box, dtype=np.float64) + np.array(((ax + cx, ay + cy), (cx - ax, cy - ay),
                                                         (-ax - cx, -ay - cy), (ax - cx, ay - cy)))


class ContinuousLines:
    """The lines as an STR-tree of segments: a footprint query costs about as much as one shapely call."""

    def __init__(self, segments: np.ndarray) -> None:
        self.segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        lines = shapely.linestrings(self.segments.reshape(-1, 2, 2)) if len(self.segments) else None
        self._tree = shapely.STRtree(lines) if lines is not None else None

    def __len__(self) -> int:
        return len(self.segments)

    def touched_by(self, box: np.ndarray) -> bool:
        """Whether the convex footprint box (4, 2) meets any line (crossing it or holding a piece of it)."""
        if self._tree is None:
            return False
        return len(self._tree.query(shapely.polygons(box), predicate="intersects")) > 0
