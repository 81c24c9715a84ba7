"""The outline of a road-surface geometry as line segments: what the side detector ray-casts against.

Its own module so that `drivable` (which builds the area from `road_surface`) and `road_surface` (which
casts rays against the lane surface's outline) both read it and not each other.
"""

from __future__ import annotations

import numpy as np
import shapely


def boundary_segments(geometry: shapely.Geometry) -> np.ndarray:
    """(M, 4) float64 `[x0, y0, x1, y1]` of every polygon ring (exteriors and holes) of `geometry`."""
    rings = []
    for poly in shapely.get_parts(geometry):
        if poly.geom_type != "Polygon" or poly.is_empty:
            continue
        rings.append(np.asarray(poly.exterior.coords))
        rings.extend(np.asarray(r.coords) for r in poly.interiors)
    if not rings:
        return np.zeros((0, 4), dtype=np.float64)
    return np.concatenate([np.hstack([r[:-1], r[1:]]) for r in rings if len(r) >= 2]).astype(np.float64)
