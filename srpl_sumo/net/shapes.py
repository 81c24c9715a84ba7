"""Polygon helpers the drivable area and the road surface share: messy map geometry made safe to union.

Real map outlines self-touch, carry near-duplicate or non-finite vertices and spikes of zero width. GEOS
overlay refuses invalid input (`TopologyException: side location conflict`, `Ring edge missing`) and
NaN vertices (`IllegalArgumentException`), so every polygon from the data goes through `polygon_from`
(non-finite vertices dropped; an invalid outline has its vertices snapped to a `SNAP_GRID_M` grid,
so that zero-width spikes fold onto themselves, then `make_valid`; polygonal parts only), and `robust_union` unions in three
tries: as given; after repairing every part and snapping it to a `SNAP_GRID_M` grid (the overlay then
runs with the same grid); part by part, leaving out a part that still fails. The last try changes the
area only by the parts it leaves out, which it counts, so a conversion still says what it dropped.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.errors import GEOSException

SNAP_GRID_M = 1e-3
"""Precision grid of the second union try: 1 mm, far below anything the drivable area resolves."""


def finite_points(points: np.ndarray) -> np.ndarray:
    """(N, 2) rows with finite x and y (masked samples stored as NaN/inf are not vertices)."""
    xy = np.asarray(points, dtype=np.float64)
    if xy.ndim != 2 or len(xy) == 0 or xy.shape[1] < 2:
        return np.zeros((0, 2))
    xy = xy[:, :2]
    return xy[np.isfinite(xy).all(axis=1)]


def polygonal(geom: shapely.Geometry) -> shapely.Geometry:
    """The polygonal parts of a geometry (make_valid can return lines and points beside polygons)."""
    if geom is None or geom.is_empty:
        return shapely.Polygon()
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    parts = [g for g in shapely.get_parts(geom) if g.geom_type in ("Polygon", "MultiPolygon") and not g.is_empty]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def repaired(geom: shapely.Geometry) -> shapely.Geometry:
    """A valid polygonal geometry covering what `geom` covers (self-touching rings, spikes repaired)."""
    if geom is None or geom.is_empty:
        return shapely.Polygon()
    if geom.is_valid:
        return polygonal(geom)
    # vertices snapped to 1 mm first: a zero-width spike then folds onto itself and make_valid returns it
    # as a line (dropped here), not as a sliver polygon
    return polygonal(shapely.make_valid(shapely.set_precision(geom, SNAP_GRID_M, mode="pointwise")))


def polygon_from(points: np.ndarray) -> shapely.Geometry:
    """A valid polygonal geometry from a data outline, empty when fewer than 3 finite vertices remain."""
    xy = finite_points(points)
    if len(xy) < 3:
        return shapely.Polygon()
    return repaired(shapely.Polygon(xy))


def robust_union(parts: Sequence[shapely.Geometry]) -> tuple[shapely.Geometry, int]:
    """Union of `parts` and how many parts had to be left out (0 unless GEOS failed on all earlier tries)."""
    parts = [p for p in parts if p is not None and not p.is_empty]
    if not parts:
        return shapely.Polygon(), 0
    try:
        return shapely.union_all(parts), 0
    except GEOSException:
        pass
    fixed = [repaired(shapely.set_precision(p, SNAP_GRID_M, mode="pointwise")) for p in parts]
    fixed = [p for p in fixed if not p.is_empty]
    try:
        return shapely.union_all(fixed, grid_size=SNAP_GRID_M), 0
    except GEOSException:
        pass
    out, dropped = shapely.Polygon(), 0
    for p in fixed:
        try:
            out = shapely.union(out, p, grid_size=SNAP_GRID_M)
        except GEOSException:
            dropped += 1
    return out, dropped


def boundary_segments(geometry: shapely.Geometry) -> np.ndarray:
    """(M, 4) float64 `[x0, y0, x1, y1]` of every exterior and interior ring of the polygonal parts."""
    rings = []
    for poly in shapely.get_parts(geometry):
        if poly.geom_type != "Polygon" or poly.is_empty:
            continue
        rings.append(np.asarray(poly.exterior.coords))
        rings.extend(np.asarray(r.coords) for r in poly.interiors)
    if not rings:
        return np.zeros((0, 4), dtype=np.float64)
    return np.concatenate([np.hstack([r[:-1], r[1:]]) for r in rings if len(r) >= 2]).astype(np.float64)
