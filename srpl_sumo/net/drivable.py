"""The drivable area: the road surface the data shows (lanes and what `road_surface` adds), and its boundary segments.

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
from . import road_surface
from .junction_area import junction_interiors
from .lane_graph import LaneGraph, _clean_xy, _lane_width, build_lane_graph
from .settings import NetSettings
from .shapes import boundary_segments, polygon_from, robust_union

__all__ = ["DrivableArea", "boundary_segments", "build_drivable_area"]

_ROAD_AREA_KINDS = ("driveway", "speed_bump", "parking", "parking_lot", "carpark_area", "drivable_area")
"""Area kinds (any case) that are road surface: WOMD/GPUDrive driveways and speed bumps, car parks and
drivable-area polygons where a converter keeps them."""


@dataclass(frozen=True, eq=False)
class DrivableArea:
    """Where a car may be: `contains` for the out-of-road test, `boundary_segments` for ray casts."""

    polygon: shapely.Geometry
    """Polygon or MultiPolygon, prepared (shapely 2) for fast point queries."""
    boundary_segments: np.ndarray
    """(M, 4) float64 `[x0, y0, x1, y1]`: the simplified exterior and interior rings."""
    parts_dropped: int = 0
    """Surface parts GEOS could not union even after repair and snapping (`shapes.robust_union`; 0 on every
    real scene seen). Not stored with the area: the conversion report keeps it."""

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


def _lane_samples(scenario: Scenario, s: NetSettings) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Per car lane: points every ~2 m along the centreline, unit tangents, half width."""
    out = []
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
        out.append((pts, tangent, 0.5 * _lane_width(lane, line.length, s)))
    return out


def _lane_surfaces(scenario: Scenario, s: NetSettings) -> list:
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
            poly = polygon_from(lane.polygon)
            if not poly.is_empty:
                parts.append(poly.buffer(s.drivable_margin_m, quad_segs=2))
    return parts


def build_drivable_area(scenario: Scenario, settings: NetSettings | None = None,
                        graph: LaneGraph | None = None) -> DrivableArea:
    """The road surface: lane surfaces (centreline buffered by width/2 + margin, or the data's lane
    polygon), shoulders up to a road edge, uncovered gaps between lane groups, data-marked road areas
    (driveways, car parks), faces of closed road-edge outlines, junction interiors (`junction_area`;
    `graph`: the scenario's lane graph, built here when not given), and where moving logged vehicles
    drove (see `road_surface`); slivers closed, simplified."""
    s = settings or NetSettings()
    parts = _lane_surfaces(scenario, s)
    lane_surface, dropped = robust_union(parts)
    edges = road_surface.edge_segments(scenario)
    kerbs = road_surface.edge_segments(scenario, outlines=False)  # outlines fill their faces whole
    samples = _lane_samples(scenario, s) if (s.shoulder_reach_m > 0 or s.lane_gap_fill_m > 0) else []
    if s.shoulder_reach_m > 0:
        parts.extend(road_surface.shoulders(samples, kerbs, s))
    parts.extend(road_surface.lane_gaps(samples, lane_surface, edges, s))
    if s.drivable_include_driveways:
        for area in scenario.map.other_areas:
            if area.kind.lower() in _ROAD_AREA_KINDS and len(area.points) >= 3:
                parts.append(polygon_from(area.points))
    if s.drivable_junction_interiors:
        parts.extend(junction_interiors(graph or build_lane_graph(scenario, s), kerbs))
    evidence = road_surface.vehicle_evidence(scenario, s)
    if evidence is not None:
        parts.append(evidence)
    if s.drivable_road_edge_rings:
        support = lane_surface if evidence is None else shapely.union(lane_surface, evidence)
        parts.extend(road_surface.ring_faces(scenario, support))
    geom, more = robust_union(parts)
    dropped = max(dropped, more)
    if not geom.is_empty:
        if s.drivable_close_m > 0:
            geom = geom.buffer(s.drivable_close_m, quad_segs=2).buffer(-s.drivable_close_m, quad_segs=2)
        if s.drivable_simplify_m > 0:  # simplifying cuts up to its tolerance off convex bends: given back
            geom = geom.simplify(s.drivable_simplify_m).buffer(s.drivable_simplify_m, join_style="mitre",
                                                               mitre_limit=2.0)
        geom = shapely.make_valid(geom)
        geom = shapely.union_all([g for g in shapely.get_parts(geom) if g.geom_type == "Polygon"])
    shapely.prepare(geom)
    segments = boundary_segments(geom)
    segments.setflags(write=False)
    return DrivableArea(geom, segments, parts_dropped=dropped)
