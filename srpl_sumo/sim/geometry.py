"""Oriented boxes, their overlap (separating axes) and ray casting, vectorised in numpy.

SUMO only sees same-lane collisions, so every crash and every lidar reading is computed here from the
objects' oriented footprints. Boxes are given by centre, heading (radians, counter-clockwise from +x),
length (along the heading) and width.
"""

from __future__ import annotations

import numpy as np

_CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # counter-clockwise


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


def box_circles(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 2) and circumradii (N,) of boxes (N, 4, 2): the cheap first test of culling."""
    centres = 0.5 * (corners[:, 0] + corners[:, 2])
    d = corners[:, 0] - centres
    return centres, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def boxes_overlap(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Which of `others` (N, 4, 2) overlap the single box (4, 2); touching counts as overlap.

    Separating-axis test for rectangles: two edge normals of each box are the only candidate axes.
    """
    others = np.asarray(others, dtype=np.float64).reshape(-1, 4, 2)
    n = others.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    axes_a = np.stack([box[1] - box[0], box[2] - box[1]])  # (2, 2)
    axes_b = np.stack([others[:, 1] - others[:, 0], others[:, 2] - others[:, 1]], axis=1)  # (N, 2, 2)
    axes = np.concatenate([np.broadcast_to(axes_a, (n, 2, 2)), axes_b], axis=1)  # (N, 4, 2)
    proj_a = np.einsum("nak,ck->nac", axes, box)  # (N, 4 axes, 4 corners)
    proj_b = np.einsum("nak,nck->nac", axes, others)
    separated = (proj_a.max(axis=2) < proj_b.min(axis=2)) | (proj_b.max(axis=2) < proj_a.min(axis=2))
    return ~separated.any(axis=1)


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


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
