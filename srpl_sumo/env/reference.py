"""The reference route: the ego's logged trajectory as a polyline with arc lengths.

Projection searches only segments near the previous arc length (a window), so a path that loops
back near itself does not make the ego jump along it.
"""

from __future__ import annotations

import numpy as np

MIN_POINT_SPACING_M = 0.05


class ReferencePath:
    """Polyline (P, 2) with cumulative arc length `s_m` (P,) and segment headings."""

    def __init__(self, xy: np.ndarray, heading_if_parked: float = 0.0) -> None:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) == 0:
            xy = np.zeros((1, 2))
        keep = np.ones(len(xy), dtype=bool)
        last = xy[0]
        for i in range(1, len(xy)):  # once per scenario, not per step
            if np.hypot(*(xy[i] - last)) >= MIN_POINT_SPACING_M:
                last = xy[i]
            else:
                keep[i] = False
        xy = xy[keep]
        if len(xy) == 1:  # a parked ego: a stub along its heading
            step = MIN_POINT_SPACING_M * np.array([np.cos(heading_if_parked), np.sin(heading_if_parked)])
            xy = np.vstack([xy, xy + step])
        self.xy = xy
        d = np.diff(xy, axis=0)
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.seg_dir = d / self.seg_len[:, None]
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])
        self.s_m = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length_m = float(self.s_m[-1])

    def project(self, x: float, y: float, s_hint_m: float, back_m: float = 15.0, ahead_m: float = 40.0
                ) -> tuple[float, float, float]:
        """(arc length, signed lateral offset (left +), path heading) of the nearest point in the window."""
        lo = np.searchsorted(self.s_m, s_hint_m - back_m, side="right") - 1
        hi = np.searchsorted(self.s_m, s_hint_m + ahead_m, side="right")
        lo, hi = max(lo, 0), min(max(hi, lo + 1), len(self.seg_len))
        p0 = self.xy[lo:hi]
        u = self.seg_dir[lo:hi]
        rel = np.array([x, y]) - p0
        along = np.clip(np.einsum("ij,ij->i", rel, u), 0.0, self.seg_len[lo:hi])
        foot = p0 + along[:, None] * u
        dist2 = ((np.array([x, y]) - foot) ** 2).sum(axis=1)
        j = int(np.argmin(dist2))
        i = lo + j
        side = u[j, 0] * rel[j, 1] - u[j, 1] * rel[j, 0]
        lateral = float(np.copysign(np.sqrt(dist2[j]), side))
        return float(self.s_m[i] + along[j]), lateral, float(self.seg_heading[i])

    def points_at(self, s_m: np.ndarray) -> np.ndarray:
        """Points (K, 2) at arc lengths `s_m` (clipped to the path)."""
        s = np.clip(s_m, 0.0, self.length_m)
        return np.stack([np.interp(s, self.s_m, self.xy[:, 0]), np.interp(s, self.s_m, self.xy[:, 1])], axis=1)
