"""Boxes over time of every accepted object, so a candidate that would overlap one is rejected."""

from __future__ import annotations

import math

import numpy as np

from ...utils.geometry import box_corners, boxes_overlap
from .spec import PARAMS


class Occupancy:
    """Boxes over time of everything accepted so far, for the rejection test of a candidate.

    Boxes are inflated by the box margins, so "no overlap" has slack. Sizes are constant per track; a
    per-track bounding box of its whole motion culls most pairs before the per-step test.
    """

    def __init__(self, num_steps: int, capacity: int = 512) -> None:
        self.n = 0
        self.T = num_steps
        self._alloc(capacity)

    def _alloc(self, capacity: int) -> None:
        old = {k: getattr(self, k)[: self.n] for k in ("x", "y", "h", "valid", "lw", "bbox")} if self.n else {}
        self.x, self.y, self.h = (np.zeros((capacity, self.T)) for _ in range(3))
        self.valid = np.zeros((capacity, self.T), bool)
        self.lw = np.zeros((capacity, 3))  # inflated length, width, bounding radius
        self.bbox = np.zeros((capacity, 4))  # min x, min y, max x, max y (valid samples)
        for k, a in old.items():
            getattr(self, k)[: self.n] = a

    @staticmethod
    def _size(length_m: float, width_m: float) -> np.ndarray:
        L, W = length_m + PARAMS.box_margin_length_m, width_m + PARAMS.box_margin_width_m
        return np.array([L, W, 0.5 * math.hypot(L, W)])

    @staticmethod
    def _bbox(x: np.ndarray, y: np.ndarray, valid: np.ndarray) -> np.ndarray:
        return np.array([x[valid].min(), y[valid].min(), x[valid].max(), y[valid].max()])

    def conflicts(self, x, y, h, length_m: float, width_m: float, valid) -> bool:
        """Whether the candidate's boxes overlap an accepted object's at any step both are valid."""
        if self.n == 0:
            return False
        L, W, r = self._size(length_m, width_m)
        bb = self._bbox(x, y, valid)
        reach = r + self.lw[: self.n, 2]
        near = np.nonzero(
            (self.bbox[: self.n, 0] - reach <= bb[2])
            & (self.bbox[: self.n, 2] + reach >= bb[0])
            & (self.bbox[: self.n, 1] - reach <= bb[3])
            & (self.bbox[: self.n, 3] + reach >= bb[1])
        )[0]
        if near.size == 0:
            return False
        both = self.valid[near] & valid[None, :]
        rr = (r + self.lw[near, 2])[:, None]
        close = both & ((self.x[near] - x) ** 2 + (self.y[near] - y) ** 2 < rr * rr)
        if not close.any():
            return False
        k, t = np.nonzero(close)
        i = near[k]
        mine = box_corners(x[t], y[t], h[t], np.full(t.size, L), np.full(t.size, W))
        theirs = box_corners(self.x[i, t], self.y[i, t], self.h[i, t], self.lw[i, 0], self.lw[i, 1])
        return bool(boxes_overlap(mine, theirs).any())

    def add(self, x, y, h, length_m: float, width_m: float, valid) -> None:
        if self.n == self.x.shape[0]:
            self._alloc(2 * self.n)
        i = self.n
        self.x[i], self.y[i], self.h[i], self.valid[i] = x, y, h, valid
        self.lw[i] = self._size(length_m, width_m)
        self.bbox[i] = self._bbox(x, y, valid)
        self.n += 1
