"""Continuous lines the ego must not touch under MetaDrive's rules: solid road lines and road edges.

MetaDrive builds every ScenarioNet road line that is not broken (solid, passing double yellow, unknown)
and every road edge as a continuous line body, and flags a vehicle whose chassis touches one
(`component/scenario_block/scenario_block.py:ScenarioBlock._construct_continuous_line`,
`type.py:MetaDriveType.is_broken_line`). Here the same lines are segments and the chassis is the
ego's footprint box.
"""

from __future__ import annotations

import numpy as np
import shapely

from ..scenario.model import Scenario


def continuous_line_segments(scenario: Scenario) -> np.ndarray:
    """(M, 4) float64 [x0, y0, x1, y1] of the scenario's non-broken road lines and all road edges."""
    lines = [p.points for p in scenario.map.road_lines if "BROKEN" not in p.kind.upper()]
    lines += [p.points for p in scenario.map.road_edges]
    segs = [np.hstack([pts[:-1], pts[1:]]) for pts in lines if len(pts) > 1]
    out = np.vstack(segs) if segs else np.zeros((0, 4))
    return out[np.isfinite(out).all(axis=1)]


class ContinuousLines:
    """The lines as an STR-tree of segments: a footprint query costs about as much as one shapely call."""

    def __init__(self, segments: np.ndarray) -> None:
        self.segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        lines = shapely.linestrings(self.segments.reshape(-1, 2, 2)) if len(self.segments) else None
        self._tree = shapely.STRtree(lines) if lines is not None else None

    def __len__(self) -> int:
        return len(self.segments)

    def touched_by(self, box: np.ndarray) -> bool:
        """Whether the convex footprint box (4, 2) meets any line (crossing it or holding a piece of it)."""
        if self._tree is None:
            return False
        return len(self._tree.query(shapely.polygons(box), predicate="intersects")) > 0
