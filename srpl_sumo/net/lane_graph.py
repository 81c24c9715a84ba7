"""Source lanes -> a clean lane graph: car lanes only, hygiene applied, links and intersections known.

What goes wrong in the data and what is done about it:
- one-point / near-zero-length lanes: contracted into a node, their predecessors bridged to their successors;
- duplicated ids or identical centrelines: the first is kept, links of the others are redirected to it;
- zero or missing widths: the data's polygon (area / length) or a default width, clipped;
- no links (nuScenes/nuPlan, GPUDrive JSON): end of A -> start of B when close and heading-aligned;
- no intersection flags (GPUDrive JSON): a lane is an intersection lane when it is a short connector
  (it has a predecessor and a successor) that crosses another lane away from both lanes' ends, or that
  leaves a fan-out node and enters a merge node (a turn with no crossing, e.g. a right turn).
  nuScenes-style data (polygons on road lanes only) marks its connectors by the missing polygon.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.spatial import cKDTree

from ..scenario.model import Lane, Scenario
from ..utils.geometry import wrap_angle
from .settings import NetSettings


@dataclass
class GraphLane:
    """A cleaned car lane: centreline (N>=2 distinct points), one width, links by lane id."""

    id: str
    xy: np.ndarray
    width_m: float
    speed_mps: float
    is_intersection: bool
    entries: set[str] = field(default_factory=set)
    exits: set[str] = field(default_factory=set)
    left: set[str] = field(default_factory=set)
    right: set[str] = field(default_factory=set)

    @property
    def length_m(self) -> float:
        d = np.diff(self.xy, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())


@dataclass
class LaneGraph:
    lanes: dict[str, GraphLane]
    aliases: dict[str, str]
    """Source lane id -> id of the graph lane that carries it (duplicates, contracted lanes map to '')."""
    stats: dict[str, int | str]


def _clean_xy(xy: np.ndarray) -> np.ndarray:
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 2:
        return xy
    keep = np.ones(len(xy), bool)
    keep[1:] = np.hypot(*np.diff(xy, axis=0).T) > 1e-3
    return xy[keep]


def _lane_width(lane: Lane, xy_len: float, s: NetSettings) -> float:
    w = lane.width[np.isfinite(lane.width)] if lane.width.size else lane.width
    w = w[w > 0.5]
    if w.size:
        width = float(np.median(w))
    elif lane.polygon is not None and len(lane.polygon) >= 3 and xy_len > 1.0:
        width = float(shapely.Polygon(lane.polygon).buffer(0).area / xy_len)
    else:
        width = s.default_lane_width_m
    return float(np.clip(width, s.min_lane_width_m, s.max_lane_width_m))


def end_heading(xy: np.ndarray, at_start: bool, probe_m: float) -> float:
    """Heading of a polyline over its first (or last) `probe_m` of arc length."""
    pts = xy if at_start else xy[::-1]
    d = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(d)])
    k = int(np.searchsorted(s, min(probe_m, s[-1])))
    k = min(max(k, 1), len(pts) - 1)
    v = pts[k] - pts[0]
    if not at_start:
        v = -v
    return float(np.arctan2(v[1], v[0]))


def _angle_diff(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    return np.abs(wrap_angle(np.asarray(a) - np.asarray(b)))


def build_lane_graph(scenario: Scenario, settings: NetSettings | None = None) -> LaneGraph:
    """Clean the scenario's car lanes and give each its links and intersection flag."""
    s = settings or NetSettings()
    stats: dict[str, int | str] = {"source_lanes": len(scenario.map.lanes)}
    car = [ln for ln in scenario.map.lanes if ln.lane_type.carries_cars]
    stats["non_car_lanes"] = len(scenario.map.lanes) - len(car)
    lanes, aliases, source, contracted = _clean_lanes(car, s, stats)

    resolved = _data_links(lanes, aliases, source, contracted)
    stats["links_from_data"] = sum(len(v) for v in resolved.values())
    without = [k for k in lanes if not source[k].has_connectivity]
    inferred = _infer_links(lanes, without, s) if without else []
    for a, b in inferred:
        resolved[a].add(b)
    stats["links_inferred"] = len(inferred)
    for a, out in resolved.items():
        for b in out:
            lanes[a].exits.add(b)
            lanes[b].entries.add(a)
    for k, gl in lanes.items():
        ln = source[k]
        gl.left = {aliases[n] for n in ln.left_neighbors if aliases.get(n)} - {k}
        gl.right = {aliases[n] for n in ln.right_neighbors if aliases.get(n)} - {k}

    stats["intersection_rule"] = _mark_intersections(lanes, source, s)
    stats["intersection_lanes"] = sum(gl.is_intersection for gl in lanes.values())
    stats["graph_lanes"] = len(lanes)
    return LaneGraph(lanes, aliases, stats)


def _clean_lanes(car: list[Lane], s: NetSettings,
                 stats: dict) -> tuple[dict[str, GraphLane], dict[str, str], dict[str, Lane], list[str]]:
    """Graph lanes of the car lanes with clean centrelines; a repeated id is dropped, a repeated geometry
    becomes an alias of the first, a lane too short to keep is contracted (alias ''). Counts go to `stats`."""
    lanes: dict[str, GraphLane] = {}
    aliases: dict[str, str] = {}
    source: dict[str, Lane] = {}
    contracted: list[str] = []
    seen_geometry: dict[bytes, str] = {}
    dup_ids = dup_geom = 0
    for ln in car:
        if ln.id in aliases:
            dup_ids += 1
            continue
        xy = _clean_xy(ln.centerline)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) >= 2 else 0.0
        if len(xy) < 2 or length < s.min_lane_length_m:
            contracted.append(ln.id)
            aliases[ln.id] = ""
            source[ln.id] = ln
            continue
        key = np.round(xy, 2).tobytes()
        if key in seen_geometry:
            dup_geom += 1
            aliases[ln.id] = seen_geometry[key]
            source[ln.id] = ln
            continue
        seen_geometry[key] = ln.id
        aliases[ln.id] = ln.id
        source[ln.id] = ln
        lanes[ln.id] = GraphLane(ln.id, xy, _lane_width(ln, length, s), max(float(ln.speed_limit_mps), s.speed_floor_mps),
                                 bool(ln.is_intersection))
    stats.update(duplicate_ids=dup_ids, duplicate_geometry=dup_geom, contracted_short_lanes=len(contracted))
    return lanes, aliases, source, contracted


def _data_links(lanes: dict[str, GraphLane], aliases: dict[str, str], source: dict[str, Lane],
                contracted: list[str]) -> dict[str, set[str]]:
    """Exits of each graph lane from the data's entry/exit lists, redirected through aliases, with
    contracted lanes bridged (their predecessors link to their successors)."""
    links: dict[str, set[str]] = {k: set() for k in source}
    with_data = [k for k, ln in source.items() if ln.has_connectivity]
    for k in with_data:
        for e in source[k].exit_lanes:
            if e in source:
                links[k].add(e)
        for e in source[k].entry_lanes:
            if e in source:
                links[e].add(k)
    for p in contracted:  # node elimination: preds(p) -> succs(p)
        preds = [k for k, out in links.items() if p in out]
        succs = links.pop(p)
        for k in preds:
            links[k].discard(p)
            links[k].update(x for x in succs if x != k)
    resolved: dict[str, set[str]] = {k: set() for k in lanes}
    for k, out in links.items():
        a = aliases.get(k, "")
        if not a:
            continue
        for e in out:
            b = aliases.get(e, "")
            if b and b != a:
                resolved[a].add(b)
    return resolved


def _mark_intersections(lanes: dict[str, GraphLane], source: dict[str, Lane], s: NetSettings) -> str:
    """Set each lane's intersection flag: from the data where it has any, else nuScenes' rule (connectors
    are the lanes without a polygon), else from geometry. Returns the rule used."""
    if any(gl.is_intersection for gl in lanes.values()):
        return "data"
    if any(source[k].polygon is not None for k in lanes) and any(source[k].polygon is None for k in lanes):
        for k, gl in lanes.items():
            gl.is_intersection = source[k].polygon is None and bool(gl.entries) and bool(gl.exits)
        return "missing polygon (nuScenes connectors)"
    for k in infer_intersection_lanes(lanes, s):
        lanes[k].is_intersection = True
    return "geometry"


def _infer_links(lanes: dict[str, GraphLane], which: list[str], s: NetSettings) -> list[tuple[str, str]]:
    """End of A -> start of B within `link_distance_m`, headings within `link_heading_deg`."""
    ids = list(lanes)
    starts = np.array([lanes[k].xy[0] for k in ids])
    start_h = np.array([end_heading(lanes[k].xy, True, s.heading_probe_m) for k in ids])
    tree = cKDTree(starts)
    wanted = set(which)
    out = []
    for a in which:
        gl = lanes[a]
        h = end_heading(gl.xy, False, s.heading_probe_m)
        for j in tree.query_ball_point(gl.xy[-1], s.link_distance_m):
            b = ids[j]
            if b == a or b not in wanted:
                continue
            if _angle_diff(h, start_h[j]) <= np.radians(s.link_heading_deg):
                out.append((a, b))
    return out


def infer_intersection_lanes(lanes: dict[str, GraphLane], s: NetSettings) -> set[str]:
    """Connectors that cross another lane away from both ends, or run from a fan-out to a merge."""
    ids = [k for k, gl in lanes.items() if gl.entries and gl.exits and gl.length_m <= s.intersection_max_length_m]
    if not ids:
        return set()
    all_ids = list(lanes)
    geoms = [shapely.LineString(lanes[k].xy) for k in all_ids]
    tree = shapely.STRtree(geoms)
    index = {k: i for i, k in enumerate(all_ids)}
    out: set[str] = set()
    for k in ids:
        gl = lanes[k]
        g = geoms[index[k]]
        ends = shapely.MultiPoint([gl.xy[0], gl.xy[-1]])
        crosses = False
        for j in tree.query(g, predicate="intersects"):
            other = all_ids[j]
            if other == k or other in gl.entries or other in gl.exits:
                continue
            inter = g.intersection(geoms[j])
            if inter.is_empty:
                continue
            o = lanes[other]
            other_ends = shapely.MultiPoint([o.xy[0], o.xy[-1]])
            pts = shapely.get_parts(shapely.extract_unique_points(inter))
            if any(p.distance(ends) > 1.0 and p.distance(other_ends) > 1.0 for p in pts):
                crosses = True
                break
        if crosses:
            out.add(k)
            continue
        fan_out = any(len(lanes[p].exits) >= 2 for p in gl.entries)
        merge = any(len(lanes[n].entries) >= 2 for n in gl.exits)
        if fan_out and merge:
            out.add(k)
    return out
