"""Oriented boxes, their overlap (separating axes) and ray casting, vectorised in numpy.

SUMO only sees same-lane collisions, so every crash and every lidar reading is computed here from the
objects' oriented footprints (corners and overlap come from srpl_sumo.utils.geometry, shared with the
synthetic generator). Boxes are given by centre, heading (radians, counter-clockwise from +x),
length (along the heading) and width.
"""

from __future__ import annotations

import numpy as np

from ..utils.geometry import box_corners, boxes_overlap, wrap_angle

__all__ = ["box_circles", "box_corners", "box_edges", "boxes_overlap", "push_out", "ray_distances", "wrap_angle"]


def box_circles(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 2) and circumradii (N,) of boxes (N, 4, 2): the cheap first test of culling."""
    centres = 0.5 * (corners[:, 0] + corners[:, 2])
    d = corners[:, 0] - centres
    return centres, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def push_out(box: np.ndarray, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a box (4, 2) overlapping boxes (N, 4, 2): the unit normals (N, 2) pointing from each other box to `box`
    along the axis of least overlap (separating axes: the 4 edge normals), and that overlap (N,) in metres, the
    distance `box` moves to come free of each."""
    others = np.asarray(others, dtype=np.float64).reshape(-1, 4, 2)
    n = len(others)
    box_edges_ = np.stack([box[1] - box[0], box[2] - box[1]])  # (2, 2)
    other_edges = np.stack([others[:, 1] - others[:, 0], others[:, 2] - others[:, 1]], axis=1)  # (N, 2, 2)
    edges = np.concatenate([np.broadcast_to(box_edges_, (n, 2, 2)), other_edges], axis=1)  # (N, 4, 2)
    axes = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    a = np.einsum("ck,nak->nac", box, axes)  # (N, 4 axes, 4 corners)
    b = np.einsum("nck,nak->nac", others, axes)
    overlap = np.minimum(a.max(-1), b.max(-1)) - np.maximum(a.min(-1), b.min(-1))  # (N, 4)
    best = np.argmin(overlap, axis=1)
    rows = np.arange(n)
    normal = axes[rows, best]
    toward = box.mean(axis=0) - others.mean(axis=1)
    normal *= np.where(np.einsum("nk,nk->n", normal, toward) < 0.0, -1.0, 1.0)[:, None]
    return normal, np.maximum(overlap[rows, best], 0.0)


def box_edges(corners: np.ndarray) -> np.ndarray:
    """The 4 edges of each box as segments (N*4, 4) `[x0, y0, x1, y1]`."""
    corners = np.asarray(corners).reshape(-1, 4, 2)
    nxt = np.roll(corners, -1, axis=1)
    return np.concatenate([corners, nxt], axis=2).reshape(-1, 4)


def ray_distances(origin_xy: np.ndarray, angles_rad: np.ndarray, segments: np.ndarray, range_m: float) -> np.ndarray:
    """Distance along each ray from `origin_xy` to the nearest of `segments` (M, 4), capped at `range_m`."""
    angles_rad = np.asarray(angles_rad, dtype=np.float64)
    if len(segments) == 0:
        return np.full(angles_rad.shape, float(range_m))
    dx, dy = np.cos(angles_rad)[:, None], np.sin(angles_rad)[:, None]  # (B, 1)
    px = segments[:, 0] - origin_xy[0]  # (M,)
    py = segments[:, 1] - origin_xy[1]
    ex = segments[:, 2] - segments[:, 0]
    ey = segments[:, 3] - segments[:, 1]
    denom = dx * ey - dy * ex  # cross(d, e), (B, M)
    t_num = px * ey - py * ex  # cross(p, e), (M,)
    u_num = px * dy - py * dx  # cross(p, d), (B, M)
    # hit when t = t_num / denom >= 0 and u = u_num / denom in [0, 1]; compare without dividing
    sign = np.sign(denom)
    t_s, u_s, den_s = t_num * sign, u_num * sign, np.abs(denom)
    hit = (den_s > 1e-12) & (t_s >= 0.0) & (u_s >= 0.0) & (u_s <= den_s)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(hit, t_s / den_s, range_m)
    return np.minimum(t.min(axis=1), range_m)

