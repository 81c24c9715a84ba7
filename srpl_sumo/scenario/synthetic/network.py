"""The road network while it is built: roads and their lanes, intersection connections, map features.

Drafts are mutable while building and frozen into the model's `Lane`s and `Polyline`s at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...utils.geometry import wrap_angle
from ..model import Lane, LaneType, MapData, Polyline
from .paths import arclength, bezier, curvature, heading_of, offset, tangents
from .spec import PARAMS


@dataclass
class LaneDraft:
    id: str
    centerline: np.ndarray
    width_m: float
    road: Road | None
    is_intersection: bool = False
    entry: list[str] = field(default_factory=list)
    exit: list[str] = field(default_factory=list)
    left: list[str] = field(default_factory=list)
    right: list[str] = field(default_factory=list)
    speed_limit_mps: float = 13.0
    turn: str = "straight"

    @property
    def length_m(self) -> float:
        return float(self.geometry()[3])

    def geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Centreline, tangent heading, curvature, length (cached: routes reuse lanes many times)."""
        cached = self.__dict__.get("_geometry")
        if cached is None or cached[0] is not self.centerline:
            t = tangents(self.centerline)
            geo = (
                self.centerline,
                np.arctan2(t[:, 1], t[:, 0]),
                curvature(self.centerline),
                float(arclength(self.centerline)[-1]),
            )
            self.__dict__["_geometry"] = cached = geo
        return cached


@dataclass
class Road:
    id: str
    ref: np.ndarray  # reference (centre) line from node a to node b
    n_lanes: int  # per direction
    lane_width_m: float
    speed_limit_mps: float
    a: int | None  # intersection index at the start, None for a map boundary
    b: int | None
    fwd: list[str] = field(default_factory=list)  # a -> b, index 0 innermost
    bwd: list[str] = field(default_factory=list)  # b -> a

    @property
    def half_width_m(self) -> float:
        return self.n_lanes * self.lane_width_m

    @property
    def kerb_m(self) -> float:
        """Distance from the reference line to the road edge (lanes plus the parking strip)."""
        return self.half_width_m + PARAMS.parking_strip_m


@dataclass
class Approach:
    road: Road
    at_start: bool  # the road's start (a) is at this node
    theta: float  # outward direction from the node

    @property
    def incoming(self) -> list[str]:
        return self.road.bwd if self.at_start else self.road.fwd

    @property
    def outgoing(self) -> list[str]:
        return self.road.fwd if self.at_start else self.road.bwd


class LayoutError(RuntimeError):
    """Roads of a drawn layout cross each other away from an intersection: draw again."""


class RoadNetwork:
    """Roads meeting at intersection nodes; `lanes` holds every lane draft by id, in creation order."""

    def __init__(self) -> None:
        self.lanes: dict[str, LaneDraft] = {}
        self.roads: list[Road] = []
        self.nodes: list[np.ndarray] = []
        self.node_radius: list[float] = []
        self.approaches: list[list[Approach]] = []
        self.edges: list[np.ndarray] = []
        self.crosswalks: list[np.ndarray] = []

    def add_node(self, centre: np.ndarray, radius_m: float) -> None:
        self.nodes.append(centre)
        self.node_radius.append(radius_m)
        self.approaches.append([])

    def add_road(
        self, rid: str, ref: np.ndarray, n: int, width: float, speed: float, a: int | None, b: int | None
    ) -> Road:
        """A road of `n` lanes per direction from node `a` to node `b` (None: the map's boundary)."""
        road = Road(rid, ref, n, width, speed, a, b)
        for i in range(n):
            off = (i + 0.5) * width
            f = LaneDraft(f"lane-{len(self.lanes)}", offset(ref, -off), width, road, speed_limit_mps=speed)
            self.lanes[f.id] = f
            road.fwd.append(f.id)
            g = LaneDraft(f"lane-{len(self.lanes)}", offset(ref, off)[::-1].copy(), width, road, speed_limit_mps=speed)
            self.lanes[g.id] = g
            road.bwd.append(g.id)
        self.roads.append(road)
        if a is not None:
            self.approaches[a].append(Approach(road, True, heading_of(ref, 0)))
        if b is not None:
            self.approaches[b].append(Approach(road, False, heading_of(ref, -1) + np.pi))
        return road

    def check_layout(self) -> None:
        """Roads may meet only at their intersections: refuse layouts where carriageways cross."""
        import shapely

        bodies = []
        trim = PARAMS.layout_end_trim_m
        for r in self.roads:
            s = arclength(r.ref)
            core = r.ref[(s > trim) & (s < s[-1] - trim)]
            if len(core) < 2:
                raise LayoutError(r.id)
            bodies.append(shapely.LineString(core).buffer(r.kerb_m + PARAMS.layout_clearance_m))
        ends = [{r.a, r.b} - {None} for r in self.roads]
        for i in range(len(bodies)):
            for j in range(i + 1, len(bodies)):
                if not ends[i] & ends[j] and bodies[i].intersects(bodies[j]):
                    raise LayoutError(f"{self.roads[i].id} crosses {self.roads[j].id}")
        for ni, c in enumerate(self.nodes):
            zone = shapely.Point(c).buffer(self.node_radius[ni] - PARAMS.layout_clearance_m)
            for r, body, e in zip(self.roads, bodies, ends):
                if ni not in e and body.intersects(zone):
                    raise LayoutError(f"{r.id} crosses intersection {ni}")

    def connect(self, ni: int) -> None:
        """Intersection lanes at node `ni`: from each approach's incoming lanes to the others' outgoing ones."""
        for p in self.approaches[ni]:
            for a_id, b_id, turn in _lane_pairs(p.incoming, self._turn_options(ni, p)):
                self._add_connection(a_id, b_id, turn)

    def _turn_options(self, ni: int, p: Approach) -> dict[str, Approach]:
        """The other approaches of node `ni` by the turn that reaches them from `p`."""
        options: dict[str, Approach] = {}
        for q in self.approaches[ni]:
            if q is p:
                continue
            delta = float(wrap_angle(q.theta - (p.theta + np.pi)))
            turn = "straight" if abs(delta) < PARAMS.straight_max_deviation_rad else ("left" if delta > 0 else "right")
            options[turn] = q
        return options

    def _add_connection(self, a_id: str, b_id: str, turn: str) -> None:
        a, b = self.lanes[a_id], self.lanes[b_id]
        cl = bezier(a.centerline[-1], heading_of(a.centerline, -1), b.centerline[0], heading_of(b.centerline, 0))
        speed = min(a.speed_limit_mps, b.speed_limit_mps)
        turn_speed = max(PARAMS.turn_speed_factor * speed, PARAMS.turn_speed_min_mps)
        lane = LaneDraft(
            f"lane-{len(self.lanes)}",
            cl,
            0.5 * (a.width_m + b.width_m),
            None,
            True,
            speed_limit_mps=speed if turn == "straight" else turn_speed,
            turn=turn,
        )
        self.lanes[lane.id] = lane
        lane.entry.append(a_id)
        lane.exit.append(b_id)
        a.exit.append(lane.id)
        b.entry.append(lane.id)

    def set_neighbours(self) -> None:
        """Left/right neighbours of each road lane within its direction (index 0 innermost)."""
        for r in self.roads:
            for group in (r.fwd, r.bwd):
                for i, lid in enumerate(group):
                    lane = self.lanes[lid]
                    lane.left = [group[i - 1]] if i > 0 else []
                    lane.right = [group[i + 1]] if i + 1 < len(group) else []

    def add_map_features(self, rng: np.random.Generator) -> None:
        """Road edges (both kerbs of every road, a curve between neighbouring approaches) and crosswalks."""
        for r in self.roads:
            self.edges += [offset(r.ref, r.kerb_m), offset(r.ref, -r.kerb_m)]
        for ni in range(len(self.nodes)):
            aps = sorted(self.approaches[ni], key=lambda ap: float(wrap_angle(ap.theta)))
            for k, p in enumerate(aps):
                q = aps[(k + 1) % len(aps)]
                self.edges.append(bezier(_edge_end(p, left=True), p.theta + np.pi, _edge_end(q, left=False), q.theta))
            for p in aps:
                if rng.random() < PARAMS.crosswalk_probability:
                    self.crosswalks.append(self._crosswalk(ni, p))

    def _crosswalk(self, ni: int, ap: Approach) -> np.ndarray:
        u = np.array([math.cos(ap.theta), math.sin(ap.theta)])
        n = np.array([-u[1], u[0]])
        c = self.nodes[ni] + (self.node_radius[ni] - PARAMS.crosswalk_inset_m) * u
        hw, d = ap.road.kerb_m, PARAMS.crosswalk_half_depth_m
        pts = [c - d * u - hw * n, c + d * u - hw * n, c + d * u + hw * n, c - d * u + hw * n]
        return np.array(pts + [pts[0]])

    def to_map(self, lane_polygons: bool) -> MapData:
        """The frozen map: lanes (with surface polygons where asked), lane markings, edges, crosswalks."""
        lanes = tuple(_frozen_lane(d, lane_polygons and not d.is_intersection) for d in self.lanes.values())
        lines = []
        for r in self.roads:
            lines.append(Polyline(f"line-{len(lines)}", "ROAD_LINE_SOLID_DOUBLE_YELLOW", r.ref))
            for i in range(1, r.n_lanes):
                for side in (1, -1):
                    marking = offset(r.ref, side * i * r.lane_width_m)
                    lines.append(Polyline(f"line-{len(lines)}", "ROAD_LINE_BROKEN_SINGLE_WHITE", marking))
        edges = tuple(Polyline(f"edge-{i}", "ROAD_EDGE_BOUNDARY", e) for i, e in enumerate(self.edges))
        crosswalks = tuple(Polyline(f"crosswalk-{i}", "CROSSWALK", c) for i, c in enumerate(self.crosswalks))
        return MapData(lanes, edges, tuple(lines), crosswalks)


def _lane_pairs(inc: list[str], options: dict[str, Approach]) -> list[tuple[str, str, str]]:
    """(incoming lane, outgoing lane, turn) of one approach: every lane goes straight where it can, the
    innermost also turns left and the outermost right; without a straight option the lanes split in half."""
    pairs: list[tuple[str, str, str]] = []
    if "straight" in options:
        out = options["straight"].outgoing
        pairs += [(lid, out[min(i, len(out) - 1)], "straight") for i, lid in enumerate(inc)]
        if "left" in options:
            pairs.append((inc[0], options["left"].outgoing[0], "left"))
        if "right" in options:
            pairs.append((inc[-1], options["right"].outgoing[-1], "right"))
        return pairs
    half = (len(inc) + 1) // 2
    if "left" in options:
        out = options["left"].outgoing
        pairs += [(inc[i], out[min(i, len(out) - 1)], "left") for i in range(half)]
    if "right" in options:
        out = options["right"].outgoing
        outer = inc[half:] if len(inc) > 1 else inc
        pairs += [(lid, out[-1 - min(r, len(out) - 1)], "right") for r, lid in enumerate(reversed(outer))]
    return pairs


def _edge_end(ap: Approach, left: bool) -> np.ndarray:
    """Where the road edge on the given side of the outward direction meets the node zone."""
    hw, ref = ap.road.kerb_m, ap.road.ref
    if ap.at_start:
        return offset(ref, hw if left else -hw)[0]
    return offset(ref, -hw if left else hw)[-1]


def _frozen_lane(d: LaneDraft, with_polygon: bool) -> Lane:
    polygon = None
    if with_polygon:
        left = offset(d.centerline, 0.5 * d.width_m)
        right = offset(d.centerline, -0.5 * d.width_m)
        polygon = np.concatenate([left, right[::-1]])
    return Lane(
        d.id,
        d.centerline,
        np.full(len(d.centerline), d.width_m),
        float(d.speed_limit_mps),
        LaneType.SURFACE_STREET,
        tuple(d.entry),
        tuple(d.exit),
        tuple(d.left),
        tuple(d.right),
        d.is_intersection,
        polygon,
        True,
    )
