"""Plane geometry shared by the stages: angle wrapping, oriented boxes and their overlap.

It lives upstream of every stage, so the synthetic generator (scenario) and the simulator (sim) test
overlaps with the same code. Boxes are given by centre, heading (radians, counter-clockwise from +x),
length (along the heading) and width.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_scalar(angle_rad: float) -> float:
    """One float angle wrapped to [-pi, pi), without a numpy round trip (the env's per-step headings)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def box_corners(x: np.ndarray, y: np.ndarray, heading: np.ndarray, length_m: np.ndarray,
                width_m: np.ndarray) -> np.ndarray:
    """Corners (N, 4, 2) of N oriented boxes, counter-clockwise starting front-left."""
    x, y, heading = np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(heading)
    c, s = np.cos(heading), np.sin(heading)
    half_l, half_w = 0.5 * np.asarray(length_m, dtype=np.float64), 0.5 * np.asarray(width_m, dtype=np.float64)
    lx, ly = half_l * c, half_l * s  # half-length along the heading
    wx, wy = -half_w * s, half_w * c  # half-width to the left
    out = np.empty(x.shape + (4, 2))
    out[:, 0, 0], out[:, 0, 1] = x + lx + wx, y + ly + wy
    out[:, 1, 0], out[:, 1, 1] = x - lx + wx, y - ly + wy
    out[:, 2, 0], out[:, 2, 1] = x - lx - wx, y - ly - wy
    out[:, 3, 0], out[:, 3, 1] = x + lx - wx, y + ly - wy
    return out


def boxes_overlap(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Which of `others` (N, 4, 2) overlap `box`: one box (4, 2), or one box per other (N, 4, 2) to test pairs.

    Touching counts as overlap. Separating-axis test for rectangles: two edge normals of each box are the
    only candidate axes.
    """
    others = np.asarray(others, dtype=np.float64).reshape(-1, 4, 2)
    n = others.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    box = np.broadcast_to(np.asarray(box, dtype=np.float64), others.shape)
    axes_a = np.stack([box[:, 1] - box[:, 0], box[:, 2] - box[:, 1]], axis=1)  # (N, 2, 2)
    axes_b = np.stack([others[:, 1] - others[:, 0], others[:, 2] - others[:, 1]], axis=1)  # (N, 2, 2)
    axes = np.concatenate([axes_a, axes_b], axis=1)  # (N, 4, 2)
    proj_a = np.einsum("nak,nck->nac", axes, box)  # (N, 4 axes, 4 corners)
    proj_b = np.einsum("nak,nck->nac", axes, others)
    separated = (proj_a.max(axis=2) < proj_b.min(axis=2)) | (proj_b.max(axis=2) < proj_a.min(axis=2))
    return ~separated.any(axis=1)
