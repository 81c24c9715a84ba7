"""Continuous lines the ego must not touch under MetaDrive's rules: solid road lines and road edges.

MetaDrive builds every ScenarioNet road line that is not broken (solid, passing double yellow, unknown)
and every road edge as a continuous line body, and flags a vehicle whose chassis touches one
(`component/scenario_block/scenario_block.py:ScenarioBlock._construct_continuous_line`,
`type.py:MetaDriveType.is_broken_line`). Here the same lines are segments and the chassis is the
ego's footprint box.
"""

from __future__ import annotations

import numpy as np

from ..scenario.model import Scenario


def continuous_line_segments(scenario: Scenario) -> np.ndarray:
    """(M, 4) float64 [x0, y0, x1, y1] of the scenario's non-broken road lines and all road edges."""
    lines = [p.points for p in scenario.map.road_lines if "BROKEN" not in p.kind.upper()]
    lines += [p.points for p in scenario.map.road_edges]
    segs = [np.hstack([pts[:-1], pts[1:]]) for pts in lines if len(pts) > 1]
    out = np.vstack(segs) if segs else np.zeros((0, 4))
    return out[np.isfinite(out).all(axis=1)]


def box_touches_segments(box: np.ndarray, segments: np.ndarray) -> bool:
    """Whether any segment (M, 4) meets the convex box (4, 2): crosses an edge or lies inside it."""
    if len(segments) == 0:
        return False
    centre = box.mean(axis=0)
    reach = float(np.max(np.hypot(*(box - centre).T)))
    a, b = segments[:, :2], segments[:, 2:]
    ab = b - a
    t = np.clip(((centre - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
    near = np.hypot(*(a + t[:, None] * ab - centre).T) <= reach
    if not near.any():
        return False
    a, b = a[near], b[near]
    if _inside(box, a).any():
        return True
    for k in range(4):
        if _segments_cross(box[k], box[(k + 1) % 4], a, b).any():
            return True
    return False


def _inside(box: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points inside a convex quadrilateral (either winding)."""
    signs = []
    for k in range(4):
        p, q = box[k], box[(k + 1) % 4]
        signs.append((q[0] - p[0]) * (pts[:, 1] - p[1]) - (q[1] - p[1]) * (pts[:, 0] - p[0]))
    s = np.stack(signs)
    return (s >= 0).all(axis=0) | (s <= 0).all(axis=0)


def _segments_cross(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether segment p-q meets each segment a-b (proper crossings and touching)."""
    def orient(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    d1, d2 = orient(a, b, p), orient(a, b, q)
    d3, d4 = orient(p, q, a), orient(p, q, b)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~((d1 == 0) & (d2 == 0) & (d3 == 0) & (d4 == 0))
