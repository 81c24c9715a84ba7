"""Network plan -> SUMO plain XML (nodes, edges with explicit lane shapes and widths, connections)."""

from __future__ import annotations

import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import shapely

from ..utils.io import atomic_write_text
from .network import NetworkPlan


def shape_attr(xy: np.ndarray) -> str:
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in xy)


def _mean_shape(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Centre line between two polylines, both resampled at the same arc-length fractions."""
    n = max(len(a), len(b), 2)

    def resample(xy: np.ndarray) -> np.ndarray:
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        f = np.linspace(0.0, s[-1], n)
        return np.stack([np.interp(f, s, xy[:, 0]), np.interp(f, s, xy[:, 1])], axis=1)

    return 0.5 * (resample(a) + resample(b))


def junction_shapes(plan: NetworkPlan) -> dict[str, np.ndarray]:
    """Junction outline = union of its intersection lanes' surfaces (flat ends): the road lanes end on
    it, so netconvert neither cuts nor extends them (its own shapes move lane ends by metres)."""
    parts: dict[str, list] = {}
    for c in plan.connections:
        if not c.via:
            continue
        node = plan.edges[c.from_edge].to_node
        for v in c.via:
            gl = plan.lanes[v]
            parts.setdefault(node, []).append(shapely.LineString(gl.xy).buffer(0.5 * gl.width_m, cap_style="flat", quad_segs=2))
    touching: dict[str, list] = {}
    for e in plan.edges.values():
        for k in e.lanes:
            gl = plan.lanes[k]
            surface = shapely.LineString(gl.xy).buffer(0.5 * gl.width_m, cap_style="flat", quad_segs=2)
            touching.setdefault(e.from_node, []).append(surface)
            touching.setdefault(e.to_node, []).append(surface)
    out = {}
    for node, geoms in parts.items():
        u = shapely.union_all(geoms)
        if node in touching:  # road lanes must end on the outline, not inside it (netconvert cuts them)
            u = u.difference(shapely.union_all(touching[node]))
        if u.geom_type != "Polygon":
            u = u.buffer(0.5, quad_segs=1).buffer(-0.5, quad_segs=1)
        if u.geom_type != "Polygon":
            u = max(shapely.get_parts(u), key=lambda g: g.area)
        u = u.simplify(0.05)
        if u.geom_type == "Polygon" and not u.is_empty:
            out[node] = np.asarray(u.exterior.coords)[:-1]
    return out


def write_plain_xml(plan: NetworkPlan, directory: Path, prefix: str = "plain",
                    tls_nodes: frozenset[str] = frozenset()) -> dict[str, Path]:
    """Write `<prefix>.nod.xml`, `.edg.xml`, `.con.xml`; every connection explicit, dead ends marked."""
    directory = Path(directory)
    shapes = junction_shapes(plan)
    nod = ["<nodes>"]
    for n in plan.nodes.values():
        kind = "traffic_light" if n.id in tls_nodes else "priority"
        attrs = f'id="{n.id}" x="{n.xy[0]:.3f}" y="{n.xy[1]:.3f}" type="{kind}"'
        if n.id in shapes:
            attrs += f' shape="{shape_attr(shapes[n.id])}"'
        nod.append(f"  <node {attrs}/>")
    nod.append("</nodes>\n")

    edg = ["<edges>"]
    for e in plan.edges.values():
        lanes = [plan.lanes[k] for k in e.lanes]
        speed = max(gl.speed_mps for gl in lanes)
        if len(lanes) == 1:
            shape, widths = lanes[0].xy, [lanes[0].width_m]
        else:  # custom lane shapes would lose their ends to the node position: spread lanes from a centre line
            shape = _mean_shape(lanes[0].xy, lanes[-1].xy)
            spacing = float(np.mean(e.spacing_m)) if e.spacing_m else float(np.mean([gl.width_m for gl in lanes]))
            widths = [spacing] * len(lanes)
        edg.append(f'  <edge id="{e.id}" from="{e.from_node}" to="{e.to_node}" numLanes="{len(lanes)}" '
                   f'speed="{speed:.2f}" spreadType="center" shape="{shape_attr(shape)}">')
        for i, (gl, w) in enumerate(zip(lanes, widths)):
            edg.append(f'    <lane index="{i}" width="{w:.3f}" speed="{gl.speed_mps:.2f}">')
            edg.append(f'      <param key="source_lane" value={quoteattr(gl.id)}/>')
            edg.append("    </lane>")
        edg.append("  </edge>")
    edg.append("</edges>\n")

    con = ["<connections>"]
    with_out = set()
    for c in plan.connections:
        with_out.add(c.from_edge)
        attrs = f'from="{c.from_edge}" to="{c.to_edge}" fromLane="{c.from_lane}" toLane="{c.to_lane}"'
        if c.shape is not None and len(c.shape) >= 2:
            attrs += f' shape="{shape_attr(c.shape)}"'
        con.append(f"  <connection {attrs}/>")
    for eid in plan.edges:
        if eid not in with_out:
            con.append(f'  <connection from="{eid}"/>')
    con.append("</connections>\n")

    paths = {"nodes": directory / f"{prefix}.nod.xml", "edges": directory / f"{prefix}.edg.xml",
             "connections": directory / f"{prefix}.con.xml"}
    atomic_write_text(paths["nodes"], "\n".join(nod))
    atomic_write_text(paths["edges"], "\n".join(edg))
    atomic_write_text(paths["connections"], "\n".join(con))
    return paths


_LANE_TAG = re.compile(r'<lane id="(e\d+_\d+)"([^>]*?)(/?)>')


def restore_lane_shapes(net_file: Path, plan: NetworkPlan) -> int:
    """Put the source centrelines back on the network's road lanes (shape and length).

    netconvert slides lane ends along junction outlines by up to a few metres and spreads the lanes
    of a multi-lane edge at one spacing; junction logic (foes, right of way) does not depend on that,
    so the written network carries the source geometry exactly. Returns the number of lanes restored.
    """
    shapes = {f"{eid}_{i}": plan.lanes[k].xy for eid, e in plan.edges.items() for i, k in enumerate(e.lanes)}
    text = Path(net_file).read_text(encoding="utf-8")
    restored = 0

    def restorer(source: dict[str, np.ndarray]):
        def fix(m: re.Match) -> str:
            nonlocal restored
            xy = source.get(m.group(1))
            if xy is None:
                return m.group(0)
            restored += 1
            return f'<lane id="{m.group(1)}"{_with_shape(m.group(2), xy)}{m.group(3)}>'
        return fix

    text = _LANE_TAG.sub(restorer(shapes), text)
    text = _INTERNAL_LANE_TAG.sub(restorer(_internal_shapes(text)), text)
    atomic_write_text(net_file, text)
    return restored


SHAPE_TOLERANCE_M = 0.05
"""Lane shapes written into the network are simplified to this tolerance: SUMO computes junction
foes from the internal lanes' shapes at every load, and its load time grows with their point count
(figures in DESIGN.md; `benchmarks/perf/bench_env.py` reports reset times); the length attribute keeps the
unsimplified source length."""


def _with_shape(attrs: str, xy: np.ndarray) -> str:
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    if len(xy) > 2:
        xy = np.asarray(shapely.LineString(xy).simplify(SHAPE_TOLERANCE_M, preserve_topology=False).coords)
    attrs = re.sub(r' length="[^"]*"', f' length="{max(length, 0.1):.2f}"', attrs)
    return re.sub(r' shape="[^"]*"', f' shape="{shape_attr(xy)}"', attrs)


_INTERNAL_LANE_TAG = re.compile(r'<lane id="(:[^"]+)"([^>]*?)(/?)>')
_CONNECTION_TAG = re.compile(r"<connection ([^>]*?)/?>")
_ATTR = re.compile(r'(\w+)="([^"]*)"')


def _parse_shape(text: str) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")[:2]] for p in text.split()], dtype=np.float64)


def _split_at_lengths(xy: np.ndarray, lengths: list[float]) -> list[np.ndarray]:
    """Cut a polyline into pieces whose lengths are proportional to `lengths`."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    total = float(sum(lengths))
    cuts = [s[-1] * c / total for c in np.cumsum(lengths)[:-1]] if total > 0 else []
    pieces, start = [], 0.0
    for end in [*cuts, s[-1]]:
        inside = (s > start + 1e-6) & (s < end - 1e-6)
        p0 = [np.interp(start, s, xy[:, 0]), np.interp(start, s, xy[:, 1])]
        p1 = [np.interp(end, s, xy[:, 0]), np.interp(end, s, xy[:, 1])]
        pieces.append(np.vstack([p0, xy[inside], p1]))
        start = end
    return pieces


def _internal_shapes(net_text: str) -> dict[str, np.ndarray]:
    """Internal lane id -> its piece of the custom (source) shape of the connection it belongs to.

    netconvert cuts a custom connection shape where it meets its own (moved) lane ends and splits it at
    internal junctions; the source shape is cut at the same length fractions and put back."""
    lengths = {m.group(1): float(re.search(r' length="([^"]*)"', m.group(2)).group(1))
               for m in _INTERNAL_LANE_TAG.finditer(net_text) if ' length="' in m.group(2)}
    nxt: dict[str, str] = {}
    heads: list[tuple[str, np.ndarray]] = []
    for m in _CONNECTION_TAG.finditer(net_text):
        a = dict(_ATTR.findall(m.group(1)))
        via = a.get("via")
        if not via:
            continue
        if a.get("from", "").startswith(":"):
            nxt[f"{a['from']}_{a.get('fromLane', '0')}"] = via
        elif a.get("shape"):
            heads.append((via, _parse_shape(a["shape"])))
    out: dict[str, np.ndarray] = {}
    for via, shape in heads:
        chain = [via]
        while chain[-1] in nxt and len(chain) < 8:
            chain.append(nxt[chain[-1]])
        if len(shape) < 2 or any(v not in lengths for v in chain):
            continue
        for v, piece in zip(chain, _split_at_lengths(shape, [lengths[v] for v in chain])):
            out[v] = piece
    return out
