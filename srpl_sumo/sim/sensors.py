"""Range sensors of the observation: a lidar to object boxes and a side detector to road boundaries.

Both cast all beams at once (numpy, no loop over beams or objects) and only against what can be in
range: objects by a circumcircle-distance test and then each facing box edge against only the beams
inside its angular span; boundary segments through a coarse grid whose per-cell candidate sets are
computed once per visited cell and then reused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..utils import checks
from .geometry import box_circles, ray_distances

_NEXT_CORNER = np.array([1, 2, 3, 0])
_SPAN_SLACK_BEAMS = 1e-6
"""Angular spans are widened by this (in beams) so rounding never drops a beam; the exact test decides."""


@dataclass(frozen=True)
class RangeSensorConfig:
    """Beam layout of one range sensor."""

    num_beams: int = 120
    """Beams evenly spread over 360 degrees, beam 0 straight ahead, counter-clockwise."""
    range_m: float = 50.0
    """Maximum range; a beam that hits nothing reads this."""

    def __post_init__(self) -> None:
        checks.positive_int(self, "num_beams")
        checks.positive_float(self, "range_m")

    @property
    def beam_angles_rad(self) -> np.ndarray:
        return np.arange(self.num_beams) * (2.0 * np.pi / self.num_beams)


class Lidar:
    """Beams from the ego centre to object boxes (vehicles, pedestrians, cyclists, static objects)."""

    def __init__(self, config: RangeSensorConfig | None = None) -> None:
        self.config = config or RangeSensorConfig(120, 50.0)
        self._angles = self.config.beam_angles_rad
        self._cos, self._sin = np.cos(self._angles), np.sin(self._angles)

    def scan(self, x: float, y: float, heading: float, corners: np.ndarray,
             circles: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Distances (num_beams,) in metres to the boxes `corners` (N, 4, 2), counter-clockwise corners.

        Only boxes within range and only the edges facing the ego are cast against (a ray always meets
        a front face first). With the ego centre inside a box every beam reads 0 (sensor covered).
        `circles`: the boxes' (centres, radii) when the caller already has them (`box_circles`).
        """
        corners = np.asarray(corners).reshape(-1, 4, 2)
        range_m = self.config.range_m
        if len(corners) == 0:
            return np.full(self.config.num_beams, range_m)
        centres, radius = circles if circles is not None else box_circles(corners)
        dx, dy = centres[:, 0] - x, centres[:, 1] - y
        reach = range_m + radius
        near = dx * dx + dy * dy <= reach * reach
        if not near.any():
            return np.full(self.config.num_beams, range_m)
        p = corners[near] - (x, y)  # corners relative to the ego (n, 4, 2)
        e = p[:, _NEXT_CORNER] - p  # edges
        px, py, ex, ey = p[..., 0], p[..., 1], e[..., 0], e[..., 1]
        t_num = px * ey - py * ex  # cross(p, e) < 0 exactly when the edge faces the ego
        facing = t_num < 0.0
        if not facing.any(axis=1).all():
            return np.zeros(self.config.num_beams)
        px, py, ex, ey, t_num = px[facing], py[facing], ex[facing], ey[facing], t_num[facing]
        # Only the beams inside each edge's angular span (from its end, the clockwise-most point as seen
        # from the ego, counter-clockwise to its start) can meet it: a few beams per edge instead of all.
        beams = self.config.num_beams
        per_rad = beams / (2.0 * math.pi)
        a_end = (np.arctan2(py + ey, px + ex) - heading) * per_rad
        span = (((np.arctan2(py, px) - heading) * per_rad) - a_end) % beams
        first = np.ceil(a_end - _SPAN_SLACK_BEAMS).astype(np.int64)
        count = np.floor(a_end + span + _SPAN_SLACK_BEAMS).astype(np.int64) - first + 1
        total = int(count.sum())
        if total == 0:
            return np.full(beams, range_m)
        edge = np.repeat(np.arange(len(count)), count)
        beam = (first[edge] + np.arange(total) - np.repeat(np.cumsum(count) - count, count)) % beams
        c, s = math.cos(heading), math.sin(heading)
        bx = (self._cos * c - self._sin * s)[beam]  # beam directions
        by = (self._sin * c + self._cos * s)[beam]
        ex, ey, px, py = ex[edge], ey[edge], px[edge], py[edge]
        denom = bx * ey - by * ex  # cross(d, e); a facing edge is hit only where it is < 0
        u_num = px * by - py * bx  # hit point at u = u_num / denom in [0, 1]
        hit = (denom < 0.0) & (u_num <= 0.0) & (u_num >= denom)
        t = np.where(hit, t_num[edge] / np.where(hit, denom, -1.0), range_m)
        out = np.full(beams, range_m)
        np.minimum.at(out, beam, t)
        return out


class BoundaryIndex:
    """Segments (M, 4) bucketed on a square grid; `near(x, y)` gives the segments that can be in range."""

    def __init__(self, segments: np.ndarray, range_m: float, cell_m: float = 10.0) -> None:
        self.segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        self.range_m = float(range_m)
        self.cell_m = float(cell_m)
        self._cache: dict[tuple[int, int], np.ndarray] = {}
        seg = self.segments
        self._lo = np.minimum(seg[:, 0:2], seg[:, 2:4])
        self._hi = np.maximum(seg[:, 0:2], seg[:, 2:4])

    def near(self, x: float, y: float) -> np.ndarray:
        """Segments whose bounding box meets the ego cell grown by the range (a superset of hits)."""
        key = (int(np.floor(x / self.cell_m)), int(np.floor(y / self.cell_m)))
        hit = self._cache.get(key)
        if hit is None:
            lo = np.array(key, dtype=np.float64) * self.cell_m - self.range_m
            hi = lo + self.cell_m + 2.0 * self.range_m
            mask = (self._hi[:, 0] >= lo[0]) & (self._lo[:, 0] <= hi[0]) & (self._hi[:, 1] >= lo[1]) & (
                self._lo[:, 1] <= hi[1])
            hit = self.segments[mask]
            self._cache[key] = hit
        return hit


class SideDetector:
    """Beams from the ego centre to the drivable-area boundary segments."""

    def __init__(self, boundary_segments: np.ndarray, config: RangeSensorConfig | None = None,
                 cell_m: float = 10.0) -> None:
        self.config = config or RangeSensorConfig(12, 50.0)
        self._angles = self.config.beam_angles_rad
        self.index = BoundaryIndex(boundary_segments, self.config.range_m, cell_m)

    def scan(self, x: float, y: float, heading: float) -> np.ndarray:
        """Distances (num_beams,) in metres to the nearest boundary along each beam."""
        return ray_distances(np.array([x, y]), self._angles + heading, self.index.near(x, y), self.config.range_m)
