"""The drivable area: union of lane surfaces (+ data-marked road), and its boundary segments.

The side detector ray-casts against `boundary_segments` and the out-of-road cost asks `contains`, both
every step, so the polygon is simplified and prepared, and stored as WKB + a segment array that load
in well under a millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ..scenario.model import Scenario
from ..utils.io import atomic_write
from .lane_graph import _clean_xy, _lane_width
from .settings import NetSettings

_ROAD_AREA_KINDS = ("driveway", "speed_bump")


@dataclass(frozen=True, eq=False)
class DrivableArea:
    """Where a car may be: `contains` for the out-of-road test, `boundary_segments` for ray casts."""

    polygon: shapely.Geometry
    """Polygon or MultiPolygon, prepared (shapely 2) for fast point queries."""
    boundary_segments: np.ndarray
    """(M, 4) float64 `[x0, y0, x1, y1]`: the simplified exterior and interior rings."""

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) points -> (N,) bool, True inside or on the boundary."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return shapely.intersects_xy(self.polygon, xy[:, 0], xy[:, 1])

    def save(self, path: Path) -> Path:
        wkb = np.frombuffer(shapely.to_wkb(self.polygon), dtype=np.uint8)

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(f, boundary_segments=self.boundary_segments, polygon_wkb=wkb)

        return atomic_write(path, write)

    @classmethod
    def load(cls, path: Path) -> DrivableArea:
        with np.load(path, allow_pickle=False) as z:
            segments = np.array(z["boundary_segments"], dtype=np.float64)
            polygon = shapely.from_wkb(z["polygon_wkb"].tobytes())
        shapely.prepare(polygon)
        segments.setflags(write=False)
        return cls(polygon, segments)


def boundary_segments(geometry: shapely.Geometry) -> np.ndarray:
    rings = []
    for poly in shapely.get_parts(geometry):
        if poly.geom_type != "Polygon" or poly.is_empty:
            continue
        rings.append(np.asarray(poly.exterior.coords))
        rings.extend(np.asarray(r.coords) for r in poly.interiors)
    if not rings:
        return np.zeros((0, 4), dtype=np.float64)
    return np.concatenate([np.hstack([r[:-1], r[1:]]) for r in rings if len(r) >= 2]).astype(np.float64)


def _ray_hits(origins: np.ndarray, dirs: np.ndarray, seg: np.ndarray, reach: float) -> np.ndarray:
    """Distance along each ray to the nearest segment within `reach` (inf where none)."""
    p = seg[:, :2][None]
    r = (seg[:, 2:] - seg[:, :2])[None]
    o = origins[:, None]
    d = dirs[:, None]
    denom = d[..., 0] * r[..., 1] - d[..., 1] * r[..., 0]
    q = p - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (q[..., 0] * r[..., 1] - q[..., 1] * r[..., 0]) / denom
        u = (q[..., 0] * d[..., 1] - q[..., 1] * d[..., 0]) / denom
    ok = (np.abs(denom) > 1e-9) & (t > 0) & (t <= reach) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf).min(axis=1)


def _shoulders(scenario: Scenario, s: NetSettings) -> list:
    """Road between a lane and the road edge beside it (shoulders, parking strips, lanes missing from
    the map): strips from the lane's border to the edge, where an edge lies within reach."""
    segs = [np.hstack([p.points[:-1], p.points[1:]]) for p in scenario.map.road_edges if len(p.points) >= 2]
    if not segs:
        return []
    seg = np.concatenate(segs)
    tree = shapely.STRtree(shapely.linestrings(seg.reshape(-1, 2, 2)))
    strips = []
    for lane in scenario.map.lanes:
        if not lane.lane_type.carries_cars:
            continue
        xy = _clean_xy(lane.centerline)
        if len(xy) < 2:
            continue
        line = shapely.LineString(xy)
        n = max(int(line.length / 2.0), 1)
        pts = shapely.get_coordinates(shapely.line_interpolate_point(line, np.linspace(0, 1, n + 1), normalized=True))
        tangent = np.gradient(pts, axis=0)
        tangent /= np.maximum(np.hypot(tangent[:, 0], tangent[:, 1]), 1e-9)[:, None]
        half = 0.5 * _lane_width(lane, line.length, s)
        near = tree.query(line.buffer(half + s.shoulder_reach_m, quad_segs=1))
        if len(near) == 0:
            continue
        local = seg[near]
        for sign in (1.0, -1.0):
            normal = sign * np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
            hit = _ray_hits(pts, normal, local, half + s.shoulder_reach_m)
            ok = np.isfinite(hit) & (hit > half)
            i = np.flatnonzero(ok[:-1] & ok[1:])
            if len(i) == 0:
                continue
            far = pts + normal * np.where(ok, hit, 0.0)[:, None]
            quads = np.stack([pts[i], pts[i + 1], far[i + 1], far[i], pts[i]], axis=1)
            g = shapely.polygons(quads)
            strips.extend(g[shapely.is_valid(g) & (shapely.area(g) > 0)].tolist())
    return strips


def build_drivable_area(scenario: Scenario, settings: NetSettings | None = None) -> DrivableArea:
    """Lane surfaces (centreline buffered by width/2 + margin, or the data's lane polygon), driveways,
    slivers closed, simplified."""
    s = settings or NetSettings()
    parts = []
    for lane in scenario.map.lanes:
        xy = _clean_xy(lane.centerline)
        if len(xy) == 0:
            continue
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) >= 2 else 0.0
        width = _lane_width(lane, length, s)
        line = shapely.LineString(xy) if len(xy) >= 2 else shapely.Point(xy[0])
        parts.append(line.buffer(width / 2 + s.drivable_margin_m, quad_segs=4))
        if lane.polygon is not None and len(lane.polygon) >= 3:
            parts.append(shapely.make_valid(shapely.Polygon(lane.polygon)).buffer(s.drivable_margin_m, quad_segs=2))
    if s.shoulder_reach_m > 0:
        parts.extend(_shoulders(scenario, s))
    if s.drivable_include_driveways:
        for area in scenario.map.other_areas:
            if area.kind.lower() in _ROAD_AREA_KINDS and len(area.points) >= 3:
                parts.append(shapely.make_valid(shapely.Polygon(area.points)))
    if not parts:
        geom = shapely.Polygon()
    else:
        geom = shapely.union_all(parts)
        if s.drivable_close_m > 0:
            geom = geom.buffer(s.drivable_close_m, quad_segs=2).buffer(-s.drivable_close_m, quad_segs=2)
        if s.drivable_simplify_m > 0:
            geom = geom.simplify(s.drivable_simplify_m)
        geom = shapely.make_valid(geom)
        geom = shapely.union_all([g for g in shapely.get_parts(geom) if g.geom_type == "Polygon"])
    shapely.prepare(geom)
    segments = boundary_segments(geom)
    segments.setflags(write=False)
    return DrivableArea(geom, segments)
