"""The reference route: the ego's logged trajectory as a polyline with arc lengths.

Projection searches only segments near the previous arc length (a window), so a path that loops
back near itself does not make the ego jump along it.
"""

from __future__ import annotations

import math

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
        self._x, self._y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
        d = np.diff(xy, axis=0)
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.seg_dir = d / self.seg_len[:, None]
        self._ux, self._uy = np.ascontiguousarray(self.seg_dir[:, 0]), np.ascontiguousarray(self.seg_dir[:, 1])
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])
        self.s_m = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length_m = float(self.s_m[-1])

    def project(self, x: float, y: float, s_hint_m: float, back_m: float = 15.0, ahead_m: float = 40.0
                ) -> tuple[float, float, float]:
        """(arc length, signed lateral offset (left +), path heading) of the nearest point in the window."""
        lo = np.searchsorted(self.s_m, s_hint_m - back_m, side="right") - 1
        hi = np.searchsorted(self.s_m, s_hint_m + ahead_m, side="right")
        lo, hi = max(lo, 0), min(max(hi, lo + 1), len(self.seg_len))
        ux, uy = self._ux[lo:hi], self._uy[lo:hi]
        rx, ry = x - self._x[lo:hi], y - self._y[lo:hi]
        along = np.minimum(np.maximum(rx * ux + ry * uy, 0.0), self.seg_len[lo:hi])
        dx, dy = rx - along * ux, ry - along * uy
        dist2 = dx * dx + dy * dy
        j = int(np.argmin(dist2))
        i = lo + j
        side = float(ux[j] * ry[j] - uy[j] * rx[j])
        lateral = math.copysign(math.sqrt(float(dist2[j])), side)
        return float(self.s_m[i] + along[j]), lateral, float(self.seg_heading[i])

    def local_coordinates(self, x: float, y: float, s_hint_m: float, back_m: float = 15.0, ahead_m: float = 40.0
                          ) -> tuple[float, float, float]:
        """(longitudinal, lateral (left +), heading) relative to the nearest segment's line, not clamped to
        the segment: MetaDrive's `InterpolatingLine.local_coordinates`, so the longitudinal runs below 0
        before the start and past the length beyond the end, and the lateral is the perpendicular offset."""
        lo = np.searchsorted(self.s_m, s_hint_m - back_m, side="right") - 1
        hi = np.searchsorted(self.s_m, s_hint_m + ahead_m, side="right")
        lo, hi = max(lo, 0), min(max(hi, lo + 1), len(self.seg_len))
        ux, uy = self._ux[lo:hi], self._uy[lo:hi]
        rx, ry = x - self._x[lo:hi], y - self._y[lo:hi]
        raw = rx * ux + ry * uy
        along = np.minimum(np.maximum(raw, 0.0), self.seg_len[lo:hi])
        dx, dy = rx - along * ux, ry - along * uy
        j = int(np.argmin(dx * dx + dy * dy))
        i = lo + j
        return float(self.s_m[i] + raw[j]), float(ux[j] * ry[j] - uy[j] * rx[j]), float(self.seg_heading[i])

    def points_at(self, s_m: np.ndarray) -> np.ndarray:
        """Points (K, 2) at arc lengths `s_m` (clipped to the path)."""
        x, y = self.coords_at(s_m)
        return np.stack([x, y], axis=1)

    def coords_at(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) arrays at arc lengths `s_m`; beyond the ends the end points (np.interp clamps)."""
        return np.interp(s_m, self.s_m, self._x), np.interp(s_m, self.s_m, self._y)
