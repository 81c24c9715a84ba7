"""Road surface the lanes leave out: gaps between lane groups, outlines the data draws, where cars drove.

Three sources, each kept inside what the data says is a kerb (a road edge):
- `lane_gaps`: a strip from a lane's border across an uncovered gap to the next lane surface, when the
  gap is at most `lane_gap_fill_m` wide, the far lane runs alongside (its border within
  `LANE_GAP_HEADING_DEG` of parallel) and no road edge lies in between (painted medians, gaps between
  lane groups of one wide road; a kerbed median is a road edge and stays a boundary);
- `ring_faces`: the regions that closed road-edge rings enclose an odd number of times (even-odd
  rule: an outline's holes are not road). Rings the data marks as drivable-area outlines
  (`DRIVABLE_OUTLINE_KINDS`) count whole; other closed edges (a WOMD kerb around a traffic island)
  only where a face holds lane surface or a logged vehicle's drive, so an island stays off road;
- `vehicle_evidence`: where moving logged vehicles other than the ego really drove (their boxes,
  shrunk by `evidence_shrink_m` against box inflation), which covers car-park aisles, driveways and
  lanes missing from the map. Parked vehicles, pedestrians and cyclists are no evidence (cars park on
  pavements, cyclists ride on them).
"""

from __future__ import annotations

import numpy as np
import shapely

from ..scenario.model import ObjectType, Scenario
from .settings import NetSettings
from .shapes import boundary_segments, finite_points, polygon_from, robust_union

LANE_GAP_HEADING_DEG = 30.0
"""A gap is filled only towards a lane surface whose border runs within this angle of the lane."""
RING_CLOSE_M = 1.0
"""A road edge whose ends lie within this of each other is a closed ring."""
MIN_FACE_EVIDENCE_M2 = 4.0
"""A face of non-outline rings counts as road when lanes or drives cover at least this much of it."""
OUTLINE_CLIP_M = 20.0
"""Outline faces are clipped to the lanes' and drives' bounding box grown by this (a city's drivable
area reaches far beyond the scene's map)."""
DRIVABLE_OUTLINE_KINDS = ("DRIVABLE_AREA_BOUNDARY",)
"""Road-edge kinds that outline the whole drivable surface (the nuScenes reader's drivable-area rings)."""


def edge_segments(scenario: Scenario, outlines: bool = True) -> np.ndarray:
    """(M, 4) segments of every road edge (`outlines=False`: without drivable-area outlines)."""
    segs = [np.hstack([p.points[:-1, :2], p.points[1:, :2]]) for p in scenario.map.road_edges
            if len(p.points) >= 2 and (outlines or p.kind.upper() not in DRIVABLE_OUTLINE_KINDS)]
    if not segs:
        return np.zeros((0, 4))
    seg = np.concatenate(segs).astype(np.float64)
    return seg[np.isfinite(seg).all(axis=1)]  # a masked (non-finite) vertex ends the edge there


class RayCaster:
    """Rays against a fixed segment set, all rays at once: candidate (ray, segment) pairs from an
    STRtree query around each ray's origin, then one vectorised intersection per pair."""

    def __init__(self, seg: np.ndarray) -> None:
        self.seg = seg
        self.tree = shapely.STRtree(shapely.linestrings(seg.reshape(-1, 2, 2))) if len(seg) else None

    def pairs(self, origins: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.tree is None or len(origins) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        ray, seg = self.tree.query(shapely.points(origins), predicate="dwithin", distance=float(np.max(reach)))
        return ray, seg

    def first_hits(self, pairs: tuple[np.ndarray, np.ndarray], origins: np.ndarray, dirs: np.ndarray,
                   t_min: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per ray, the distance to the nearest crossing beyond `t_min` and within `reach` (inf where
        none) and that segment's index (-1 where none)."""
        best = np.full(len(origins), np.inf)
        which = np.full(len(origins), -1)
        ray, k = pairs
        if len(ray) == 0:
            return best, which
        seg = self.seg[k]
        r = seg[:, 2:] - seg[:, :2]
        d = dirs[ray]
        q = seg[:, :2] - origins[ray]
        denom = d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (q[:, 0] * r[:, 1] - q[:, 1] * r[:, 0]) / denom
            u = (q[:, 0] * d[:, 1] - q[:, 1] * d[:, 0]) / denom
        ok = (np.abs(denom) > 1e-9) & (t > t_min[ray]) & (t <= reach[ray]) & (u >= 0) & (u <= 1)
        ray, k, t = ray[ok], k[ok], t[ok]
        if len(ray) == 0:
            return best, which
        order = np.lexsort((t, ray))
        ray, k, t = ray[order], k[order], t[order]
        first = np.r_[True, ray[1:] != ray[:-1]]
        best[ray[first]] = t[first]
        which[ray[first]] = k[first]
        return best, which


def _strips(pts: np.ndarray, near: np.ndarray, far: np.ndarray, ok: np.ndarray, lane_of: np.ndarray) -> list:
    """Quads between consecutive samples of one lane where both are `ok`. On the inner side of a curve the
    two rays cross and the quad is a bow-tie: its convex hull is the strip between them (dropping it left
    gaps that logged drivers cutting a bend were judged off road in)."""
    i = np.flatnonzero(ok[:-1] & ok[1:] & (lane_of[:-1] == lane_of[1:]))
    if len(i) == 0:
        return []
    quads = np.stack([near[i], near[i + 1], far[i + 1], far[i], near[i]], axis=1)
    g = shapely.polygons(quads)
    bad = ~shapely.is_valid(g)
    g[bad] = shapely.convex_hull(g[bad])
    return g[shapely.area(g) > 0].tolist()


def stacked(samples: list[tuple[np.ndarray, np.ndarray, float]]) -> tuple[np.ndarray, ...]:
    """Samples of all lanes as flat arrays: points, tangents, half widths, lane index."""
    if not samples:
        z = np.zeros((0, 2))
        return z, z, np.zeros(0), np.zeros(0, np.int64)
    pts = np.concatenate([p for p, _, _ in samples])
    tan = np.concatenate([t for _, t, _ in samples])
    half = np.concatenate([np.full(len(p), h) for p, _, h in samples])
    lane = np.concatenate([np.full(len(p), i) for i, (p, _, _) in enumerate(samples)])
    return pts, tan, half, lane


def shoulders(samples: list[tuple[np.ndarray, np.ndarray, float]], edges: np.ndarray, s: NetSettings) -> list:
    """Road between a lane and the road edge beside it (shoulders, parking strips, lanes missing from
    the map): strips from the lane's centre to the edge, where an edge lies within reach."""
    pts, tan, half, lane = stacked(samples)
    caster = RayCaster(edges)
    reach = half + s.shoulder_reach_m
    pairs = caster.pairs(pts, reach)
    strips = []
    for sign in (1.0, -1.0):
        normal = sign * np.stack([-tan[:, 1], tan[:, 0]], axis=1)
        hit, _ = caster.first_hits(pairs, pts, normal, np.zeros(len(pts)), reach)
        ok = np.isfinite(hit) & (hit > half)
        strips += _strips(pts, pts, pts + normal * np.where(ok, hit, 0.0)[:, None], ok, lane)
    return strips


def lane_gaps(samples: list[tuple[np.ndarray, np.ndarray, float]], lane_surface: shapely.Geometry,
              edges: np.ndarray, s: NetSettings) -> list:
    """Strips across uncovered gaps of at most `lane_gap_fill_m` between a lane and a parallel lane
    surface, where no road edge crosses the gap. `samples`: per lane (points, unit tangents, half width)."""
    if s.lane_gap_fill_m <= 0 or lane_surface.is_empty or not samples:
        return []
    border = boundary_segments(lane_surface)  # the lane surface's outline, as the side detector sees it
    if len(border) == 0:
        return []
    pts, tan, half, lane = stacked(samples)
    reach = half + 0.5 + s.lane_gap_fill_m
    lanes, kerbs = RayCaster(border), RayCaster(edges)
    lane_pairs, kerb_pairs = lanes.pairs(pts, reach), kerbs.pairs(pts, reach)
    sin_max = np.sin(np.radians(LANE_GAP_HEADING_DEG))
    strips = []
    for sign in (1.0, -1.0):
        normal = sign * np.stack([-tan[:, 1], tan[:, 0]], axis=1)
        exit_t, _ = lanes.first_hits(lane_pairs, pts, normal, 0.5 * half, reach)
        enter_t, j = lanes.first_hits(lane_pairs, pts, normal, np.where(np.isfinite(exit_t), exit_t, reach) + 0.05, reach)
        edge_t, _ = kerbs.first_hits(kerb_pairs, pts, normal, np.zeros(len(pts)), reach)
        seg = border[np.maximum(j, 0)]
        seg_dir = seg[:, 2:] - seg[:, :2]
        seg_dir /= np.maximum(np.hypot(seg_dir[:, 0], seg_dir[:, 1]), 1e-9)[:, None]
        parallel = np.abs(seg_dir[:, 0] * normal[:, 0] + seg_dir[:, 1] * normal[:, 1]) < sin_max
        with np.errstate(invalid="ignore"):
            gap = np.where(np.isfinite(enter_t), enter_t - exit_t, np.inf)
        ok = (gap <= s.lane_gap_fill_m) & (edge_t > enter_t) & (j >= 0) & parallel
        near = pts + normal * np.where(ok, exit_t - 0.05, 0.0)[:, None]
        far = pts + normal * np.where(ok, enter_t + 0.05, 0.0)[:, None]
        strips += _strips(pts, near, far, ok, lane)
    return strips


def vehicle_evidence(scenario: Scenario, s: NetSettings) -> shapely.Geometry | None:
    """Union of the (shrunk) boxes of moving logged vehicles other than the ego, every
    `evidence_step_stride`-th valid step; None when there is none or it is turned off."""
    if not s.drivable_from_logged_vehicles:
        return None
    boxes = []
    for t in scenario.tracks:
        if t.id == scenario.ego_id or t.object_type is not ObjectType.VEHICLE:
            continue
        steps = np.flatnonzero(t.valid & np.isfinite(t.x) & np.isfinite(t.y) & np.isfinite(t.heading))
        if len(steps) < 2:
            continue
        xy = np.stack([t.x[steps], t.y[steps]], axis=1)
        if np.hypot(*(xy.max(axis=0) - xy.min(axis=0))) < s.parked_displacement_m:
            continue
        keep = steps[:: s.evidence_step_stride]
        length = np.where(t.length[keep] > 0.5, t.length[keep], 4.5) - 2 * s.evidence_shrink_m
        width = np.where(t.width[keep] > 0.5, t.width[keep], 1.9) - 2 * s.evidence_shrink_m
        boxes.append(_boxes(t.x[keep], t.y[keep], t.heading[keep], np.maximum(length, 0.2), np.maximum(width, 0.2)))
    if not boxes:
        return None
    polys = shapely.polygons(np.concatenate(boxes))
    return robust_union(polys[shapely.is_valid(polys)].tolist())[0]


def _boxes(x: np.ndarray, y: np.ndarray, h: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """(N, 5, 2) closed rings of oriented boxes."""
    c, sn = np.cos(h), np.sin(h)
    dx = np.array([0.5, 0.5, -0.5, -0.5, 0.5])
    dy = np.array([0.5, -0.5, -0.5, 0.5, 0.5])
    lx, wy = length[:, None] * dx, width[:, None] * dy
    return np.stack([x[:, None] + c[:, None] * lx - sn[:, None] * wy,
                     y[:, None] + sn[:, None] * lx + c[:, None] * wy], axis=2)


def ring_faces(scenario: Scenario, support: shapely.Geometry | None) -> list:
    """Faces enclosed an odd number of times by closed road-edge rings: outline rings count whole,
    others where `support` (lane surfaces and drives) covers at least `MIN_FACE_EVIDENCE_M2`."""
    rings, outline = [], []
    for p in scenario.map.road_edges:
        pts = finite_points(p.points)
        if len(pts) < 4 or np.hypot(*(pts[0] - pts[-1])) > RING_CLOSE_M:
            continue
        poly = polygon_from(pts)
        if poly.is_empty or poly.area <= 0:
            continue
        rings.append(shapely.LinearRing(np.vstack([pts, pts[:1]])))
        outline.append(p.kind.upper() in DRIVABLE_OUTLINE_KINDS)
    if not rings:
        return []
    ring_polys = [shapely.make_valid(shapely.Polygon(r)) for r in rings]
    for rp in ring_polys:
        shapely.prepare(rp)
    faces = shapely.get_parts(shapely.polygonize(shapely.get_parts(shapely.union_all(rings))))
    clip = None
    if support is not None and not support.is_empty:
        x0, y0, x1, y1 = support.bounds
        clip = shapely.box(x0 - OUTLINE_CLIP_M, y0 - OUTLINE_CLIP_M, x1 + OUTLINE_CLIP_M, y1 + OUTLINE_CLIP_M)
    out = []
    for face in faces:
        if face.is_empty or face.area <= 0:
            continue
        probe = shapely.point_on_surface(face)
        inside = [k for k, rp in enumerate(ring_polys) if rp.contains(probe)]
        if len(inside) % 2 == 0:
            continue
        if any(outline[k] for k in inside):
            out.append(face if clip is None else shapely.intersection(face, clip))
        elif support is not None and shapely.intersection(face, support).area >= MIN_FACE_EVIDENCE_M2:
            out.append(face)
    return out
