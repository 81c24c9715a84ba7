"""Range sensors of the observation: a lidar to object boxes and a side detector to road boundaries.

Both cast all beams at once (numpy, no loop over beams or objects) and only against what can be in
range: objects by a centre-distance test, boundary segments through a coarse grid whose per-cell
candidate sets are computed once per visited cell and then reused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import box_edges, ray_distances


@dataclass(frozen=True)
class RangeSensorConfig:
    """Beam layout of one range sensor."""

    num_beams: int = 120
    """Beams evenly spread over 360 degrees, beam 0 straight ahead, counter-clockwise."""
    range_m: float = 50.0
    """Maximum range; a beam that hits nothing reads this."""

    def __post_init__(self) -> None:
        if self.num_beams < 1:
            raise ValueError(f"num_beams: must be >= 1, got {self.num_beams}")
        if not self.range_m > 0:
            raise ValueError(f"range_m: must be > 0, got {self.range_m}")

    @property
    def beam_angles_rad(self) -> np.ndarray:
        return np.arange(self.num_beams) * (2.0 * np.pi / self.num_beams)


class Lidar:
    """Beams from the ego centre to object boxes (vehicles, pedestrians, cyclists, static objects)."""

    def __init__(self, config: RangeSensorConfig | None = None) -> None:
        self.config = config or RangeSensorConfig(120, 50.0)
        self._angles = self.config.beam_angles_rad

    def scan(self, x: float, y: float, heading: float, corners: np.ndarray) -> np.ndarray:
        """Distances (num_beams,) in metres to the boxes `corners` (N, 4, 2), counter-clockwise corners.

        Only boxes within range and only the edges facing the ego are cast against (a ray always meets
        a front face first). With the ego centre inside a box every beam reads 0 (sensor covered).
        """
        corners = np.asarray(corners).reshape(-1, 4, 2)
        origin = np.array([x, y])
        if len(corners) == 0:
            return np.full(self.config.num_beams, self.config.range_m)
        centres = 0.5 * (corners[:, 0] + corners[:, 2])
        radius = np.hypot(*(corners[:, 0] - centres).T)
        near = np.hypot(centres[:, 0] - x, centres[:, 1] - y) <= self.config.range_m + radius
        edges = box_edges(corners[near]).reshape(-1, 4, 4)
        ex = edges[..., 2] - edges[..., 0]
        ey = edges[..., 3] - edges[..., 1]
        facing = ey * (x - edges[..., 0]) - ex * (y - edges[..., 1]) > 0.0  # ego on the outer side
        if (~facing.any(axis=1)).any():
            return np.zeros(self.config.num_beams)
        return ray_distances(origin, self._angles + heading, edges[facing], self.config.range_m)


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
