"""Polylines and the motion along them: offsets, curves, a lane route as one path, speed profiles."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .spec import PARAMS

_DS_M = PARAMS.centreline_step_m


def tangents(p: np.ndarray) -> np.ndarray:
    d = np.gradient(p, axis=0)
    return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]


def offset(p: np.ndarray, d_m: float) -> np.ndarray:
    """Offset a polyline to its left by `d_m` (negative: right)."""
    t = tangents(p)
    return p + d_m * np.stack([-t[:, 1], t[:, 0]], axis=1)


def arclength(p: np.ndarray) -> np.ndarray:
    d = np.diff(p, axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])


def resample(p: np.ndarray, ds: float = _DS_M) -> np.ndarray:
    s = arclength(p)
    n = max(math.ceil(s[-1] / ds), 1) + 1
    si = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(si, s, p[:, 0]), np.interp(si, s, p[:, 1])], axis=1)


def bezier(p0: np.ndarray, h0: float, p3: np.ndarray, h3: float) -> np.ndarray:
    """Cubic Bezier leaving p0 along heading h0 and arriving at p3 along h3, sampled every ~1 m."""
    chord = float(np.hypot(*(p3 - p0)))
    k = 0.4 * chord
    p1 = p0 + k * np.array([math.cos(h0), math.sin(h0)])
    p2 = p3 - k * np.array([math.cos(h3), math.sin(h3)])
    n = max(math.ceil(chord * 1.2 / _DS_M), 3) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
    return resample(pts)


def curve(start: np.ndarray, heading: float, length_m: float, kappa: np.ndarray) -> np.ndarray:
    """Polyline integrated from a curvature profile sampled every `_DS_M` (len(kappa) = n points)."""
    n = max(round(length_m / _DS_M), 1) + 1
    k = np.resize(kappa, n)
    h = heading + np.concatenate([[0.0], np.cumsum(k[:-1] * _DS_M)])
    steps = np.stack([np.cos(h[:-1]), np.sin(h[:-1])], axis=1) * _DS_M
    return start + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def heading_of(p: np.ndarray, i: int) -> float:
    t = tangents(p)[i]
    return math.atan2(t[1], t[0])


def curvature(p: np.ndarray) -> np.ndarray:
    t = tangents(p)
    h = np.unwrap(np.arctan2(t[:, 1], t[:, 0]))
    k = np.gradient(h) / np.maximum(np.hypot(*np.gradient(p, axis=0).T), 1e-9)
    if len(k) < 5:
        return k
    return np.convolve(k, np.ones(5) / 5, mode="same")


def speed_profile(s: np.ndarray, kappa: np.ndarray, v_cruise: float, v_start: float | None) -> np.ndarray:
    """Speed over arc length: cruise, slowed for curvature, reachable with bounded (de)acceleration.

    The forward/backward passes are exact closed forms: v^2(s) = min_j (v_j^2 -+ 2 a s_j) +- 2 a s.
    """
    a_acc, a_dec, a_lat = PARAMS.accel_mps2, PARAMS.decel_mps2, PARAMS.lateral_accel_mps2
    v2 = np.minimum(v_cruise, np.sqrt(a_lat / np.maximum(np.abs(kappa), 1e-4))) ** 2
    if v_start is not None:
        v2[0] = min(v2[0], v_start**2)
    v2 = np.minimum.accumulate(v2 - 2 * a_acc * s) + 2 * a_acc * s
    v2 = np.minimum.accumulate((v2 + 2 * a_dec * s)[::-1])[::-1] - 2 * a_dec * s
    return np.sqrt(np.maximum(v2, 0.0))


def arc_over_time(s: np.ndarray, v: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Arc length reached at each time (NaN once the path's end is passed).

    The speed profile is refined to `profile_cell_m` cells first: on 1 m cells a slow vehicle's speed
    would step once per cell, a spike in acceleration.
    """
    fine = np.linspace(0.0, s[-1], max(int(s[-1] / PARAMS.profile_cell_m), 1) + 1)
    v = np.sqrt(np.interp(fine, s, v * v))
    s = fine
    v_mid = np.maximum(0.5 * (v[1:] + v[:-1]), PARAMS.profile_min_speed_mps)
    t_grid = np.concatenate([[0.0], np.cumsum(np.diff(s) / v_mid)])
    out = np.interp(t_s, t_grid, s)
    out[t_s > t_grid[-1]] = np.nan
    return out


def velocity(a: np.ndarray, valid: np.ndarray, dt: float) -> np.ndarray:
    """Central differences over valid samples, one-sided at validity boundaries (0 when isolated)."""
    d = np.diff(a) / dt
    pair = valid[1:] & valid[:-1]
    fwd = np.concatenate([np.where(pair, d, np.nan), [np.nan]])
    bwd = np.concatenate([[np.nan], np.where(pair, d, np.nan)])
    both = np.stack([fwd, bwd])
    n = np.isfinite(both).sum(axis=0)
    return np.where(n > 0, np.nansum(both, axis=0) / np.maximum(n, 1), 0.0)


@dataclass
class Path:
    """A lane route as one polyline with arc length, tangent heading and curvature."""

    lanes: list[str]
    xy: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray

    @classmethod
    def of(cls, lanes: list[str], drafts: dict) -> Path:
        """The route `lanes` joined end to end; `drafts[lane_id].geometry()` gives each lane's centreline,
        heading, curvature and length."""
        geo = [drafts[lid].geometry() for lid in lanes]
        cut = [slice(None)] + [slice(1, None)] * (len(geo) - 1)
        xy = np.concatenate([g[0][c] for g, c in zip(geo, cut)])
        heading = np.unwrap(np.concatenate([g[1][c] for g, c in zip(geo, cut)]))
        kappa = np.concatenate([g[2][c] for g, c in zip(geo, cut)])
        return cls(lanes, xy, arclength(xy), heading, kappa)

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def sample(self, s_t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ok = np.isfinite(s_t)
        sc = np.where(ok, s_t, 0.0).clip(0.0, self.length_m)
        x = np.interp(sc, self.s, self.xy[:, 0])
        y = np.interp(sc, self.s, self.xy[:, 1])
        h = np.interp(sc, self.s, self.heading)
        return x, y, h

    def crop(self, s_from: float) -> Path:
        """The part of the path from arc length `s_from` on (first point interpolated)."""
        s_from = float(np.clip(s_from, 0.0, self.length_m - 1e-3))
        i = int(np.searchsorted(self.s, s_from, side="right"))
        p0 = [np.interp(s_from, self.s, self.xy[:, 0]), np.interp(s_from, self.s, self.xy[:, 1])]
        xy = np.concatenate([[p0], self.xy[i:]])
        s = np.concatenate([[0.0], self.s[i:] - s_from])
        heading = np.concatenate([[np.interp(s_from, self.s, self.heading)], self.heading[i:]])
        kappa = np.concatenate([[self.kappa[i - 1]], self.kappa[i:]])
        if s[1] - s[0] < 1e-6:
            xy, s, heading, kappa = xy[1:], s[1:], heading[1:], kappa[1:]
        return Path(self.lanes, xy, s, heading, kappa)

    def extend_back(self, length_m: float) -> Path:
        """Prepend a straight run-in, so a vehicle can enter the map at a road's open end."""
        h = self.heading[0]
        n = round(length_m / _DS_M)
        back = self.xy[0] - np.outer(np.arange(n, 0, -1) * (length_m / n), [math.cos(h), math.sin(h)])
        s_back = np.arange(n) * (length_m / n)
        return Path(
            self.lanes,
            np.concatenate([back, self.xy]),
            np.concatenate([s_back, self.s + length_m]),
            np.concatenate([np.full(n, h), self.heading]),
            np.concatenate([np.zeros(n), self.kappa]),
        )
