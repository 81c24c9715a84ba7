"""Junction interiors as road: the paved middle of a junction that no lane surface or shoulder covers.

Connector lanes cross and fan out inside a junction, leaving uncovered pockets between them (between a
left turn and the straight lanes, at a traffic island's tip) that real drivers cross. Per junction (a
connected group of intersection-lane surfaces from the lane graph), the convex hull of its lane surfaces
is cut by the road edges (kerbs, islands) into faces; a face is road when the junction's lane surfaces
cover at least `JUNCTION_FACE_COVER` of it. A kerbed island or a pavement corner that a kerb cuts off
holds no lane and stays off road. The hull is only cut by a road edge that crosses it; a kerb that ends
inside the hull does not split it (none seen to matter on the real scenes; `tests/net/test_road_surface.py`
checks the points beyond every real road edge stay off road).
"""

from __future__ import annotations

import numpy as np
import shapely

from .lane_graph import LaneGraph
from .shapes import robust_union

JUNCTION_FACE_COVER = 0.2
"""A face of a junction's hull (cut by road edges) is road when its lanes cover this share of it."""
MIN_FACE_M2 = 0.5
"""Faces smaller than this (slivers between a kerb and the hull's outline) are left out."""


def junction_surfaces(graph: LaneGraph) -> list[shapely.Geometry]:
    """One polygon per junction: the union of its intersection lanes' surfaces (centreline buffered by
    half the lane width), split into connected parts."""
    lanes = [gl for gl in graph.lanes.values() if gl.is_intersection and len(gl.xy) >= 2]
    if not lanes:
        return []
    surfaces = [shapely.LineString(gl.xy).buffer(gl.width_m / 2, quad_segs=4) for gl in lanes]
    union, _ = robust_union(surfaces)
    return [p for p in shapely.get_parts(union) if p.geom_type == "Polygon" and p.area > 0]


def junction_interiors(graph: LaneGraph, kerbs: np.ndarray) -> list[shapely.Geometry]:
    """Faces of each junction's lane-surface hull, cut by the road-edge segments `kerbs` ((M, 4)), that
    its lanes cover at least `JUNCTION_FACE_COVER` of."""
    out = []
    kerb_lines = shapely.linestrings(kerbs.reshape(-1, 2, 2)) if len(kerbs) else np.zeros(0, object)
    tree = shapely.STRtree(kerb_lines) if len(kerb_lines) else None
    for surface in junction_surfaces(graph):
        hull = shapely.convex_hull(surface)
        if hull.geom_type != "Polygon" or hull.area <= surface.area + MIN_FACE_M2:
            continue
        cuts = [] if tree is None else kerb_lines[tree.query(hull, predicate="intersects")].tolist()
        faces = [hull]
        if cuts:  # whole segments: clipped pieces end a hair off the outline and would not split it
            lines = shapely.union_all([hull.exterior, *cuts])
            faces = shapely.intersection(shapely.get_parts(shapely.polygonize(shapely.get_parts(lines))), hull)
        for face in faces:
            area = face.area
            if area < MIN_FACE_M2:
                continue
            if shapely.intersection(face, surface).area >= JUNCTION_FACE_COVER * area:
                out.append(face)
    return out
