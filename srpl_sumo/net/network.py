"""Lane graph -> a network plan: nodes, (multi-lane) edges and explicit connections.

Each intersection becomes one junction node: the intersection lanes of a cluster (lanes that share a
node or cross each other) are not edges but the shapes of the connections from the road lanes that
enter the cluster to the road lanes that leave it, so that SUMO sees and resolves their conflicts.
Road lanes that run side by side over their whole length share one multi-lane edge (lane changes);
where neighbours only partly overlap they stay separate edges, counted in the stats.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from .lane_graph import GraphLane, LaneGraph, _angle_diff, end_heading
from .settings import NetSettings


@dataclass
class PlanNode:
    id: str
    xy: tuple[float, float]
    is_junction: bool


@dataclass
class PlanEdge:
    id: str
    from_node: str
    to_node: str
    lanes: list[str]
    """Graph lane ids, index 0 = rightmost (SUMO's order)."""
    spacing_m: list[float] = field(default_factory=list)
    """Mean lateral distance between neighbouring lanes (multi-lane edges): SUMO spreads lanes by width."""


@dataclass
class PlanConnection:
    from_edge: str
    from_lane: int
    to_edge: str
    to_lane: int
    via: tuple[str, ...]
    """Intersection lanes whose concatenated centrelines are the connection's shape."""
    shape: np.ndarray | None


@dataclass
class NetworkPlan:
    nodes: dict[str, PlanNode]
    edges: dict[str, PlanEdge]
    connections: list[PlanConnection]
    lane_index: dict[str, tuple[str, int]]
    """Road lane id -> (edge id, lane index)."""
    lanes: dict[str, GraphLane]
    stats: dict[str, int] = field(default_factory=dict)


class _UnionFind:
    def __init__(self) -> None:
        self.parent: dict[object, object] = {}

    def find(self, a: object) -> object:
        self.parent.setdefault(a, a)
        root = a
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[a] != root:
            self.parent[a], a = root, self.parent[a]
        return root

    def union(self, a: object, b: object) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[rb] = ra


def _through_intersection_lanes(lanes: dict[str, GraphLane]) -> set[str]:
    """Intersection lanes on some road -> intersection... -> road path; the others become road lanes."""
    inter = {k for k, gl in lanes.items() if gl.is_intersection}
    while True:
        roads = [k for k in lanes if k not in inter]
        reach_in = _reachable(roads, lambda k: lanes[k].exits, inter)  # reachable from a road lane
        reach_out = _reachable(roads, lambda k: lanes[k].entries, inter)  # reaches a road lane
        through = reach_in & reach_out
        if through == inter:
            return inter
        inter = through


def _reachable(starts: list[str], neighbours, within: set[str]) -> set[str]:
    """Lanes of `within` reachable from `starts` through `neighbours` links that stay inside `within`."""
    seen: set[str] = set()
    stack = [b for k in starts for b in neighbours(k) if b in within]
    while stack:
        k = stack.pop()
        if k in seen:
            continue
        seen.add(k)
        stack.extend(b for b in neighbours(k) if b in within)
    return seen


def _crossing_pairs(lanes: dict[str, GraphLane], ids: list[str]) -> list[tuple[str, str]]:
    if len(ids) < 2:
        return []
    geoms = [shapely.LineString(lanes[k].xy) for k in ids]
    tree = shapely.STRtree(geoms)
    a, b = tree.query(geoms, predicate="intersects")
    return [(ids[i], ids[j]) for i, j in zip(a.tolist(), b.tolist()) if i < j]


def find_lane_groups(lanes: dict[str, GraphLane], road: list[str], s: NetSettings
                     ) -> tuple[list[list[str]], dict[tuple[str, str], float], int]:
    """Road lanes side by side over their whole length, ordered right to left; the mean lateral
    spacing of each grouped pair; and the count of neighbour pairs that could not be grouped."""
    if len(road) < 2:
        return [[k] for k in road], {}, 0
    geoms = {k: shapely.LineString(lanes[k].xy) for k in road}
    order = list(road)
    tree = shapely.STRtree([geoms[k] for k in order])
    reach = max(lanes[k].width_m for k in road) * 1.5
    ok: dict[str, set[str]] = {k: set() for k in road}
    side: dict[tuple[str, str], float] = {}
    partial = 0
    heading_tol = np.radians(s.group_heading_deg)
    a_idx, b_idx = tree.query([geoms[k].buffer(reach) for k in order], predicate="intersects")
    for i, j in zip(a_idx.tolist(), b_idx.tolist()):
        if i >= j:
            continue
        a, b = order[i], order[j]
        la, lb = lanes[a], lanes[b]
        if b in la.exits or b in la.entries:
            continue
        ha0, hb0 = end_heading(la.xy, True, s.heading_probe_m), end_heading(lb.xy, True, s.heading_probe_m)
        ha1, hb1 = end_heading(la.xy, False, s.heading_probe_m), end_heading(lb.xy, False, s.heading_probe_m)
        if _angle_diff(ha0, hb0) > heading_tol or _angle_diff(ha1, hb1) > heading_tol:
            continue
        target = 0.5 * (la.width_m + lb.width_m)
        res = _side_by_side(la, lb, geoms[a], geoms[b], target, s)
        neighbours = b in la.left or b in la.right or a in lb.left or a in lb.right
        if res is None:
            if neighbours:
                partial += 1
            continue
        ok[a].add(b)
        ok[b].add(a)
        side[(a, b)] = side[(b, a)] = res
    groups: list[list[str]] = []
    seen: set[str] = set()
    for k in road:
        if k in seen:
            continue
        comp, stack = [], [k]
        while stack:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            comp.append(x)
            stack.extend(ok[x])
        if len(comp) == 1:
            groups.append(comp)
            continue
        ref = comp[0]
        offsets = {x: (0.0 if x == ref else _signed_offset(lanes[ref], lanes[x])) for x in comp}
        ordered = sorted(comp, key=lambda x: offsets[x])
        if all(ordered[i + 1] in ok[ordered[i]] for i in range(len(ordered) - 1)):
            groups.append(ordered)
        else:
            partial += len(comp) - 1
            groups.extend([x] for x in comp)
    return groups, side, partial


def _side_by_side(la: GraphLane, lb: GraphLane, ga: shapely.LineString, gb: shapely.LineString, target: float,
                  s: NetSettings) -> float | None:
    """Mean lateral distance of b from a if b runs beside a over both whole lengths at a near-constant
    spacing (SUMO spreads the lanes of one edge at a constant spacing)."""
    len_a, len_b = ga.length, gb.length
    for g, other, length in ((ga, gb, len_b), (gb, ga, len_a)):
        p0 = other.line_locate_point(shapely.Point(g.coords[0]))
        p1 = other.line_locate_point(shapely.Point(g.coords[-1]))
        if p0 > s.group_end_tol_m or p1 < length - s.group_end_tol_m:
            return None
    n = max(int(len_a / 2.0), 2)
    pts = shapely.line_interpolate_point(ga, np.linspace(0.0, len_a, n + 1))
    d = shapely.distance(pts, gb)
    if np.abs(d - target).max() > s.group_width_tol_m or np.abs(d - d.mean()).max() > s.group_lateral_tol_m:
        return None
    return float(d.mean())


def _signed_offset(ref: GraphLane, other: GraphLane) -> float:
    g = shapely.LineString(ref.xy)
    mid = other.xy[len(other.xy) // 2] if len(other.xy) > 2 else other.xy.mean(axis=0)
    s_ref = g.line_locate_point(shapely.Point(mid))
    p = np.array(g.interpolate(s_ref).coords[0])
    q = np.array(g.interpolate(min(s_ref + 0.5, g.length)).coords[0])
    if np.allclose(p, q):
        q = p
        p = np.array(g.interpolate(max(s_ref - 0.5, 0.0)).coords[0])
    t = q - p
    v = mid - p
    cross = t[0] * v[1] - t[1] * v[0]
    return float(np.sign(cross) * np.hypot(*v)) if np.any(t) else 0.0


def plan_network(graph: LaneGraph, settings: NetSettings | None = None, group_lanes: bool = True) -> NetworkPlan:
    """Nodes from lane ends joined by links, one junction per intersection cluster, grouped edges."""
    s = settings or NetSettings()
    lanes = graph.lanes
    stats: dict[str, int] = {}
    inter = _through_intersection_lanes(lanes)
    stats["intersection_lanes_demoted"] = sum(gl.is_intersection for gl in lanes.values()) - len(inter)
    uf, inter = _merge_junctions(lanes, inter)

    road = [k for k in lanes if k not in inter and uf.find(("s", k)) != uf.find(("e", k))]
    stats["self_loop_lanes_dropped"] = sum(1 for k in lanes if k not in inter) - len(road)
    if group_lanes:
        groups, spacing, partial = find_lane_groups(lanes, road, s)
    else:
        groups, spacing, partial = [[k] for k in road], {}, 0
    for g in groups:
        for m in g[1:]:
            uf.union(("s", g[0]), ("s", m))
            uf.union(("e", g[0]), ("e", m))
    stats["neighbour_pairs_not_grouped"] = partial
    stats["multi_lane_edges"] = sum(len(g) > 1 for g in groups)
    stats["lanes_in_multi_lane_edges"] = sum(len(g) for g in groups if len(g) > 1)

    node_ids, nodes = _plan_nodes(lanes, inter, road, uf)
    edges: dict[str, PlanEdge] = {}
    lane_index: dict[str, tuple[str, int]] = {}
    for i, g in enumerate(groups):
        eid = f"e{i}"
        f, t = node_ids[uf.find(("s", g[0]))], node_ids[uf.find(("e", g[0]))]
        if f == t:
            stats["self_loop_lanes_dropped"] += len(g)
            continue
        edges[eid] = PlanEdge(eid, f, t, list(g), [spacing[(g[j], g[j + 1])] for j in range(len(g) - 1)])
        for j, k in enumerate(g):
            lane_index[k] = (eid, j)

    connections, carried_via = _plan_connections(lanes, inter, lane_index)
    stats["intersection_lanes_carried"] = len(carried_via)
    stats["intersection_lanes_not_carried"] = len(inter) - len(carried_via)
    stats["junction_nodes"] = sum(n.is_junction for n in nodes.values())
    return NetworkPlan(nodes, edges, connections, lane_index, lanes, stats)


def _merge_junctions(lanes: dict[str, GraphLane], inter: set[str]) -> tuple[_UnionFind, set[str]]:
    """Lane ends joined into nodes, every intersection cluster's ends into one junction node; a road lane
    with both ends in one junction becomes part of it (repeated, as absorbing a lane can merge clusters)."""
    for _ in range(4):
        uf = _UnionFind()
        for k, gl in lanes.items():
            uf.find(("s", k))
            uf.find(("e", k))
            for b in gl.exits:
                uf.union(("e", k), ("s", b))
        clusters = _intersection_clusters(lanes, inter, uf)
        for members in clusters.values():
            first = ("s", members[0])
            for m in members:
                uf.union(first, ("s", m))
                uf.union(first, ("e", m))
        loops = [k for k in lanes if k not in inter and uf.find(("s", k)) == uf.find(("e", k))]
        junction_roots = {uf.find(("s", m[0])) for m in clusters.values()}
        absorbed = [k for k in loops if uf.find(("s", k)) in junction_roots]
        if not absorbed:
            break
        inter |= set(absorbed)
    return uf, inter


def _intersection_clusters(lanes: dict[str, GraphLane], inter: set[str], uf: _UnionFind) -> dict[object, list[str]]:
    """Intersection lanes that link to each other, cross each other or share a node (in `uf`), by cluster."""
    cluster_uf = _UnionFind()
    inter_list = sorted(inter)
    for k in inter_list:
        cluster_uf.find(k)
        for b in lanes[k].exits:
            if b in inter:
                cluster_uf.union(k, b)
    for a, b in _crossing_pairs(lanes, inter_list):
        cluster_uf.union(a, b)
    by_node: dict[object, list[str]] = {}
    for k in inter_list:
        for end in ("s", "e"):
            by_node.setdefault(uf.find((end, k)), []).append(k)
    for members in by_node.values():
        for m in members[1:]:
            cluster_uf.union(members[0], m)
    clusters: dict[object, list[str]] = {}
    for k in inter_list:
        clusters.setdefault(cluster_uf.find(k), []).append(k)
    return clusters


def _plan_nodes(lanes: dict[str, GraphLane], inter: set[str], road: list[str],
                uf: _UnionFind) -> tuple[dict[object, str], dict[str, PlanNode]]:
    """One node per union-find root of the kept lanes' ends, at the mean of those ends."""
    junction_roots = {uf.find(("s", k)) for k in inter}
    node_pts: dict[object, list[np.ndarray]] = {}
    for k, gl in lanes.items():
        if k not in inter and k not in road:
            continue
        node_pts.setdefault(uf.find(("s", k)), []).append(gl.xy[0])
        node_pts.setdefault(uf.find(("e", k)), []).append(gl.xy[-1])
    node_ids: dict[object, str] = {}
    nodes: dict[str, PlanNode] = {}
    for i, (root, pts) in enumerate(node_pts.items()):
        nid = f"n{i}"
        node_ids[root] = nid
        c = np.mean(pts, axis=0)
        nodes[nid] = PlanNode(nid, (float(c[0]), float(c[1])), root in junction_roots)
    return node_ids, nodes


def _plan_connections(lanes: dict[str, GraphLane], inter: set[str],
                      lane_index: dict[str, tuple[str, int]]) -> tuple[list[PlanConnection], set[str]]:
    """For every pair of road lanes joined through intersection lanes, the shortest such path as a
    connection shaped by those lanes; also the intersection lanes that some connection carries."""
    best: dict[tuple[str, str], tuple[float, tuple[str, ...]]] = {}
    for a in lane_index:
        for path in _paths_through(lanes, a, inter, lane_index):
            b, via = path[-1], path[:-1]
            length = sum(lanes[v].length_m for v in via)
            key = (a, b)
            if key not in best or length < best[key][0]:
                best[key] = (length, via)
    connections = []
    carried_via: set[str] = set()
    for (a, b), (_, via) in sorted(best.items()):
        ea, ia = lane_index[a]
        eb, ib = lane_index[b]
        shape = None
        if via:
            shape = np.concatenate([lanes[v].xy if n == 0 else lanes[v].xy[1:] for n, v in enumerate(via)])
            carried_via.update(via)
        connections.append(PlanConnection(ea, ia, eb, ib, via, shape))
    return connections, carried_via


def _paths_through(lanes: dict[str, GraphLane], start: str, inter: set[str], road: dict[str, tuple[str, int]],
                   max_depth: int = 8) -> list[tuple[str, ...]]:
    """All paths start -> (intersection lanes)* -> road lane, as tuples excluding `start`."""
    out = []
    stack: list[tuple[str, tuple[str, ...]]] = [(b, (b,)) for b in lanes[start].exits]
    while stack:
        k, path = stack.pop()
        if k in road:
            out.append(path)
        elif k in inter and len(path) < max_depth:
            stack.extend((b, path + (b,)) for b in lanes[k].exits if b not in path)
    return out
