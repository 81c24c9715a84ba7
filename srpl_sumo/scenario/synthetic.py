"""Seeded procedural scenarios, so the whole benchmark runs (and is tested) with no external data.

Two flavours mimic the study's subsets: `womd-like` (91 steps = 9.1 s, many parked cars, fewer
pedestrians) and `nuplan-like` (150 steps = 15 s, slower ego, more pedestrians, lane polygons like
nuScenes/nuPlan). Each scenario is a main road (2-3 lanes per direction, gentle curves) with one or
two 3- or 4-way intersections and side roads; intersection lanes are separate `Lane`s with
`is_intersection=True` and entry/exit links in both directions. The ego follows a lane route with a
curvature- and acceleration-limited speed profile; moving vehicles follow random lane routes;
parked cars stand in the kerbside strip between the outer lane and the road edge; pedestrians walk
on sidewalks and crosswalks. Any candidate whose (slightly inflated) box would overlap an accepted
object at any step is rejected, so no two vehicles and nothing and the ego ever overlap.

Per-set statistics track the study's means because the per-scenario targets (vehicle count, ego
track length, intersection crossing, pedestrian count) are drawn from low-discrepancy sequences
indexed by the scenario's position in the set: any prefix of a set has means close to the targets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .model import Lane, LaneType, MapData, ObjectType, Polyline, Scenario, Track

GENERATOR_VERSION = 1
FLAVOURS = ("womd-like", "nuplan-like")

_DS_M = 1.0  # centreline sampling
_BOX_MARGIN_LENGTH_M = 0.6  # inflation of boxes in the overlap test, so "no overlap" has slack
_BOX_MARGIN_WIDTH_M = 0.3
_PARKING_STRIP_M = 2.6
_SIDEWALK_OFFSET_M = 1.8  # sidewalk centre beyond the road edge


@dataclass(frozen=True)
class FlavourSpec:
    """What one synthetic flavour aims at (per-scenario means are the study's subset statistics)."""

    name: str
    """Flavour name as passed to `generate_set`."""
    num_steps: int
    """Steps per scenario at `dt_s`."""
    vehicles_mean: float
    """Target mean of vehicle tracks per scenario, the ego included (ScenarioNet counts all vehicles)."""
    ego_track_length_mean_m: float
    """Target mean length of the ego's logged path."""
    intersection_ratio: float
    """Target share of scenarios whose ego path enters an intersection lane's surface."""
    pedestrians_mean: float
    """Target mean of pedestrian tracks per scenario."""
    parked_fraction: float
    """Share of the non-ego vehicles that are parked at the kerb."""
    speed_limit_range_mps: tuple[float, float]
    """Range of the roads' speed limits."""
    lane_polygons: bool
    """Give non-intersection lanes a surface polygon, as nuScenes/nuPlan lanes have."""
    dt_s: float = 0.1
    """Time step."""

    def __post_init__(self) -> None:
        if self.num_steps < 10:
            raise ValueError(f"num_steps must be >= 10, got {self.num_steps}")
        if not 0.0 <= self.intersection_ratio <= 1.0:
            raise ValueError(f"intersection_ratio must lie in [0, 1], got {self.intersection_ratio}")
        if not 0.0 <= self.parked_fraction < 1.0:
            raise ValueError(f"parked_fraction must lie in [0, 1), got {self.parked_fraction}")
        lo, hi = self.speed_limit_range_mps
        if not 0.0 < lo <= hi:
            raise ValueError(f"speed_limit_range_mps must be 0 < lo <= hi, got {self.speed_limit_range_mps}")
        if min(self.vehicles_mean, self.ego_track_length_mean_m, self.dt_s) <= 0 or self.pedestrians_mean < 0:
            raise ValueError("means and dt_s must be positive")

    @property
    def dataset(self) -> str:
        return f"synthetic-{self.name}"


FLAVOUR_SPECS: dict[str, FlavourSpec] = {
    "womd-like": FlavourSpec("womd-like", 91, 85.18, 130.45, 0.69, 11.90, 0.5, (11.0, 20.0), False),
    "nuplan-like": FlavourSpec("nuplan-like", 150, 52.18, 90.42, 0.54, 22.06, 0.45, (11.0, 15.6), True),
}

# Weyl sequences frac(u0 + i * alpha) with rationally independent alphas: per-target quantiles
_ALPHAS = {
    name: math.sqrt(p) % 1.0
    for name, p in (("cross", 2), ("ego_len", 3), ("vehicles", 5), ("pedestrians", 7), ("layout", 11))
}


def generate_set(flavour: str, count: int, seed: int) -> list[Scenario]:
    """`count` scenarios of one flavour; scenario i equals `generate_scenario(flavour, seed, index=i)`."""
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    return [generate_scenario(flavour, seed, index=i) for i in range(count)]


def generate_scenario(flavour: str, seed: int, *, index: int = 0) -> Scenario:
    """One deterministic scenario; `index` is its position in a set (it sets the target quantiles)."""
    spec = _spec(flavour)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if index < 0:
        raise ValueError(f"index must be >= 0, got {index}")
    u0 = np.random.default_rng([int(seed), 7919]).random(len(_ALPHAS))
    q = {name: (u + index * a) % 1.0 for (name, a), u in zip(_ALPHAS.items(), u0)}
    rng = np.random.default_rng([int(seed), int(index), FLAVOURS.index(flavour)])
    return _Builder(spec, rng, q, f"synth-{flavour}-{index:06d}-s{int(seed)}", int(seed), index).build()


def _spec(flavour: str) -> FlavourSpec:
    try:
        return FLAVOUR_SPECS[flavour]
    except KeyError:
        raise ValueError(f"unknown flavour {flavour!r}; choose one of {', '.join(FLAVOURS)}") from None


# ----------------------------------------------------------------------------------------------
# geometry helpers


def _tangents(p: np.ndarray) -> np.ndarray:
    d = np.gradient(p, axis=0)
    return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]


def _offset(p: np.ndarray, d_m: float) -> np.ndarray:
    """Offset a polyline to its left by `d_m` (negative: right)."""
    t = _tangents(p)
    return p + d_m * np.stack([-t[:, 1], t[:, 0]], axis=1)


def _arclength(p: np.ndarray) -> np.ndarray:
    d = np.diff(p, axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])


def _resample(p: np.ndarray, ds: float = _DS_M) -> np.ndarray:
    s = _arclength(p)
    n = max(math.ceil(s[-1] / ds), 1) + 1
    si = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(si, s, p[:, 0]), np.interp(si, s, p[:, 1])], axis=1)


def _bezier(p0: np.ndarray, h0: float, p3: np.ndarray, h3: float) -> np.ndarray:
    """Cubic Bezier leaving p0 along heading h0 and arriving at p3 along h3, sampled every ~1 m."""
    chord = float(np.hypot(*(p3 - p0)))
    k = 0.4 * chord
    p1 = p0 + k * np.array([math.cos(h0), math.sin(h0)])
    p2 = p3 - k * np.array([math.cos(h3), math.sin(h3)])
    n = max(math.ceil(chord * 1.2 / _DS_M), 3) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
    return _resample(pts)


def _curve(start: np.ndarray, heading: float, length_m: float, kappa: np.ndarray) -> np.ndarray:
    """Polyline integrated from a curvature profile sampled every `_DS_M` (len(kappa) = n points)."""
    n = max(round(length_m / _DS_M), 1) + 1
    k = np.resize(kappa, n)
    h = heading + np.concatenate([[0.0], np.cumsum(k[:-1] * _DS_M)])
    steps = np.stack([np.cos(h[:-1]), np.sin(h[:-1])], axis=1) * _DS_M
    return start + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def _heading_of(p: np.ndarray, i: int) -> float:
    t = _tangents(p)[i]
    return math.atan2(t[1], t[0])


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def boxes_overlap(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2) -> np.ndarray:
    """Separating-axis test for oriented rectangles (centre, heading, length, width); broadcasts."""
    dx, dy = x2 - x1, y2 - y1
    c1, s1, c2, s2 = np.cos(h1), np.sin(h1), np.cos(h2), np.sin(h2)
    out = np.ones(np.broadcast(dx, h1, h2).shape, bool)
    for ax, ay in ((c1, s1), (-s1, c1), (c2, s2), (-s2, c2)):
        r1 = 0.5 * l1 * np.abs(c1 * ax + s1 * ay) + 0.5 * w1 * np.abs(-s1 * ax + c1 * ay)
        r2 = 0.5 * l2 * np.abs(c2 * ax + s2 * ay) + 0.5 * w2 * np.abs(-s2 * ax + c2 * ay)
        out &= np.abs(dx * ax + dy * ay) <= r1 + r2
    return out


# ----------------------------------------------------------------------------------------------
# network drafts (mutable while building, frozen into `Lane`s at the end)


@dataclass
class _LaneDraft:
    id: str
    centerline: np.ndarray
    width_m: float
    road: _Road | None
    is_intersection: bool = False
    entry: list[str] = field(default_factory=list)
    exit: list[str] = field(default_factory=list)
    left: list[str] = field(default_factory=list)
    right: list[str] = field(default_factory=list)
    speed_limit_mps: float = 13.0
    turn: str = "straight"

    @property
    def length_m(self) -> float:
        return float(self.geometry()[3])

    def geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Centreline, tangent heading, curvature, length (cached: routes reuse lanes many times)."""
        cached = self.__dict__.get("_geometry")
        if cached is None or cached[0] is not self.centerline:
            t = _tangents(self.centerline)
            geo = (
                self.centerline,
                np.arctan2(t[:, 1], t[:, 0]),
                _curvature(self.centerline),
                float(_arclength(self.centerline)[-1]),
            )
            self.__dict__["_geometry"] = cached = geo
        return cached


@dataclass
class _Road:
    id: str
    ref: np.ndarray  # reference (centre) line from node a to node b
    n_lanes: int  # per direction
    lane_width_m: float
    speed_limit_mps: float
    a: int | None  # intersection index at the start, None for a map boundary
    b: int | None
    fwd: list[str] = field(default_factory=list)  # a -> b, index 0 innermost
    bwd: list[str] = field(default_factory=list)  # b -> a

    @property
    def half_width_m(self) -> float:
        return self.n_lanes * self.lane_width_m


@dataclass
class _Approach:
    road: _Road
    at_start: bool  # the road's start (a) is at this node
    theta: float  # outward direction from the node

    @property
    def incoming(self) -> list[str]:
        return self.road.bwd if self.at_start else self.road.fwd

    @property
    def outgoing(self) -> list[str]:
        return self.road.fwd if self.at_start else self.road.bwd


class _LayoutError(RuntimeError):
    """Roads of a drawn layout cross each other away from an intersection: draw again."""


# ----------------------------------------------------------------------------------------------
# kinematics


def _curvature(p: np.ndarray) -> np.ndarray:
    t = _tangents(p)
    h = np.unwrap(np.arctan2(t[:, 1], t[:, 0]))
    k = np.gradient(h) / np.maximum(np.hypot(*np.gradient(p, axis=0).T), 1e-9)
    if len(k) < 5:
        return k
    return np.convolve(k, np.ones(5) / 5, mode="same")


def _speed_limits(
    s: np.ndarray,
    kappa: np.ndarray,
    v_cruise: float,
    v_start: float | None,
    a_acc: float = 1.5,
    a_dec: float = 2.5,
    a_lat: float = 2.0,
) -> np.ndarray:
    """Speed over arc length: cruise, slowed for curvature, reachable with bounded (de)acceleration.

    The forward/backward passes are exact closed forms: v^2(s) = min_j (v_j^2 -+ 2 a s_j) +- 2 a s.
    """
    v2 = np.minimum(v_cruise, np.sqrt(a_lat / np.maximum(np.abs(kappa), 1e-4))) ** 2
    if v_start is not None:
        v2[0] = min(v2[0], v_start**2)
    v2 = np.minimum.accumulate(v2 - 2 * a_acc * s) + 2 * a_acc * s
    v2 = np.minimum.accumulate((v2 + 2 * a_dec * s)[::-1])[::-1] - 2 * a_dec * s
    return np.sqrt(np.maximum(v2, 0.0))


def _arc_over_time(s: np.ndarray, v: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Arc length reached at each time (NaN once the path's end is passed).

    The speed profile is refined to 0.1 m cells first: on 1 m cells a slow vehicle's speed would
    step once per cell, a spike in acceleration.
    """
    fine = np.linspace(0.0, s[-1], max(int(s[-1] / 0.1), 1) + 1)
    v = np.sqrt(np.interp(fine, s, v * v))
    s = fine
    v_mid = np.maximum(0.5 * (v[1:] + v[:-1]), 0.05)
    t_grid = np.concatenate([[0.0], np.cumsum(np.diff(s) / v_mid)])
    out = np.interp(t_s, t_grid, s)
    out[t_s > t_grid[-1]] = np.nan
    return out


@dataclass
class _Path:
    """A lane route as one polyline with arc length, tangent heading and curvature."""

    lanes: list[str]
    xy: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray

    @classmethod
    def of(cls, lanes: list[str], drafts: dict[str, _LaneDraft]) -> _Path:
        geo = [drafts[lid].geometry() for lid in lanes]
        cut = [slice(None)] + [slice(1, None)] * (len(geo) - 1)
        xy = np.concatenate([g[0][c] for g, c in zip(geo, cut)])
        heading = np.unwrap(np.concatenate([g[1][c] for g, c in zip(geo, cut)]))
        kappa = np.concatenate([g[2][c] for g, c in zip(geo, cut)])
        return cls(lanes, xy, _arclength(xy), heading, kappa)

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


# ----------------------------------------------------------------------------------------------


class _Occupancy:
    """Boxes over time of everything accepted so far, for the rejection test of a candidate.

    Sizes are constant per track; a per-track bounding box of its whole motion culls most pairs
    before the per-step test.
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
        L, W = length_m + _BOX_MARGIN_LENGTH_M, width_m + _BOX_MARGIN_WIDTH_M
        return np.array([L, W, 0.5 * math.hypot(L, W)])

    @staticmethod
    def _bbox(x: np.ndarray, y: np.ndarray, valid: np.ndarray) -> np.ndarray:
        return np.array([x[valid].min(), y[valid].min(), x[valid].max(), y[valid].max()])

    def conflicts(self, x, y, h, length_m: float, width_m: float, valid) -> bool:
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
        return bool(
            boxes_overlap(
                x[t], y[t], h[t], L, W, self.x[i, t], self.y[i, t], self.h[i, t], self.lw[i, 0], self.lw[i, 1]
            ).any()
        )

    def add(self, x, y, h, length_m: float, width_m: float, valid) -> None:
        if self.n == self.x.shape[0]:
            self._alloc(2 * self.n)
        i = self.n
        self.x[i], self.y[i], self.h[i], self.valid[i] = x, y, h, valid
        self.lw[i] = self._size(length_m, width_m)
        self.bbox[i] = self._bbox(x, y, valid)
        self.n += 1


class _Builder:
    def __init__(
        self, spec: FlavourSpec, rng: np.random.Generator, q: dict[str, float], scenario_id: str, seed: int, index: int
    ) -> None:
        self.spec, self.rng, self.q = spec, rng, q
        self.scenario_id, self.seed, self.index = scenario_id, seed, index
        self.T = spec.num_steps
        self.t_s = np.arange(self.T) * spec.dt_s
        self.crosses = q["cross"] < spec.intersection_ratio
        self.ego_length_m = spec.ego_track_length_mean_m * (0.6 + 0.8 * q["ego_len"])
        self.n_vehicles = round(spec.vehicles_mean * (0.6 + 0.8 * q["vehicles"]))
        self.n_pedestrians = round(spec.pedestrians_mean * (0.4 + 1.2 * q["pedestrians"]))

    # -- network ------------------------------------------------------------------------------

    def build(self) -> Scenario:
        for _ in range(20):
            try:
                self._layout()
                break
            except _LayoutError:
                continue
        else:  # pragma: no cover - 20 crossing layouts in a row would be a generator bug
            raise RuntimeError(f"{self.scenario_id}: no valid road layout in 20 draws")
        return self._populate()

    def _layout(self) -> None:
        rng, spec = self.rng, self.spec
        D = self.ego_length_m
        self.lanes: dict[str, _LaneDraft] = {}
        self.roads: list[_Road] = []
        self.nodes: list[np.ndarray] = []
        self.node_radius: list[float] = []
        self.approaches: list[list[_Approach]] = []
        self.crosswalks: list[np.ndarray] = []
        self.corner_edges: list[np.ndarray] = []

        n_main = int(rng.integers(2, 4))
        width = float(rng.uniform(3.3, 3.8))
        lo, hi = spec.speed_limit_range_mps
        main_speed = float(rng.uniform(lo, hi))
        # intersection centres and the ego start along the main road (arc length)
        radius = 3 * 3.8 + 7.0  # room for three lanes a side on every approach
        ego_s0 = float(rng.uniform(25.0, 70.0))
        centres: list[float] = []
        self.ego_turn = "straight"
        if self.crosses:
            c = ego_s0 + max(float(rng.uniform(0.3, 0.7)) * D, radius + 5.0)
            centres.append(c)
            if D / (self.T * spec.dt_s) < 11.0 and rng.random() < 0.45:
                self.ego_turn = "left" if rng.random() < 0.5 else "right"
            if rng.random() < 0.4:
                centres.append(c + float(rng.uniform(110.0, 160.0)))
        else:
            gap = float(rng.uniform(15.0, 40.0)) + 0.08 * D + radius
            if rng.random() < 0.6:
                centres.append(ego_s0 + D + gap)
                if rng.random() < 0.35 and ego_s0 > 0:
                    c0 = ego_s0 - float(rng.uniform(15.0, 35.0)) - radius
                    if c0 - radius > 20.0 and centres[0] - c0 > 100.0:
                        centres.insert(0, c0)
            else:
                c0 = float(rng.uniform(40.0, 70.0))
                centres.append(c0)
                ego_s0 = c0 + gap
        end_need = max(ego_s0 + 1.1 * D + 25.0, centres[-1] + radius + float(rng.uniform(40.0, 90.0)))
        main_len = float(end_need)
        # gentle curvature away from intersections, so approaches are straight and opposite
        n_pts = round(main_len / _DS_M) + 1
        s_grid = np.arange(n_pts) * _DS_M
        kappa = np.zeros(n_pts)
        for _ in range(int(rng.integers(1, 4))):
            mu, sig = rng.uniform(0, main_len), rng.uniform(20, 60)
            kappa += rng.uniform(-1 / 110, 1 / 110) * np.exp(-0.5 * ((s_grid - mu) / sig) ** 2)
        for c in centres:
            kappa *= 1.0 - np.exp(-0.5 * ((s_grid - c) / (radius + 18.0)) ** 2 * 2.0)
            kappa[np.abs(s_grid - c) < radius + 12.0] = 0.0
        h0 = float(rng.uniform(-np.pi, np.pi))
        origin = rng.uniform(-50.0, 50.0, size=2)
        main_ref = _curve(origin, h0, main_len, kappa)
        main_ref_s = _arclength(main_ref)

        # nodes
        for c in centres:
            i = int(np.searchsorted(main_ref_s, c))
            self.nodes.append(main_ref[i].copy())
            self.node_radius.append(radius)
            self.approaches.append([])
        cuts = [0.0]
        for c in centres:
            cuts += [c - radius, c + radius]
        cuts.append(main_len)
        for k in range(len(cuts) // 2):
            a_s, b_s = cuts[2 * k], cuts[2 * k + 1]
            sel = (main_ref_s >= a_s - 1e-9) & (main_ref_s <= b_s + 1e-9)
            ref = _resample(main_ref[sel])
            a = k - 1 if k > 0 else None
            b = k if k < len(centres) else None
            road = self._add_road(f"main-{k}", ref, n_main, width, main_speed, a, b)
            if a_s <= ego_s0 < b_s:
                self.ego_road, self.ego_offset_m = road, ego_s0 - a_s

        # side roads
        for ni, c in enumerate(centres):
            i = int(np.searchsorted(main_ref_s, c))
            h_main = _heading_of(main_ref, i)
            four_way = rng.random() < 0.5
            sides = [1, -1] if four_way else [int(rng.choice([1, -1]))]
            turn_side = 1 if self.ego_turn == "left" else -1
            if self.crosses and ni == 0 and self.ego_turn != "straight" and turn_side not in sides:
                sides = [turn_side]
            for side in sides:
                theta = h_main + side * (np.pi / 2 + rng.uniform(-0.17, 0.17))
                length = float(rng.uniform(60.0, 110.0))
                if self.crosses and ni == 0 and self.ego_turn != "straight" and side == turn_side:
                    length = max(length, D + 40.0)
                n_side = int(rng.integers(2, 4)) if rng.random() < 0.5 else 2
                side_kappa = np.zeros(round(length / _DS_M) + 1)
                bend = rng.uniform(-1 / 250, 1 / 250)
                side_kappa[25:] = bend
                start = self.nodes[ni] + radius * np.array([math.cos(theta), math.sin(theta)])
                ref = _curve(start, float(theta), length, side_kappa)
                self._add_road(
                    f"side-{len(self.roads)}",
                    ref,
                    n_side,
                    float(rng.uniform(3.3, 3.8)),
                    float(rng.uniform(lo, hi)),
                    ni,
                    None,
                )
        self._check_layout()
        for ni in range(len(self.nodes)):
            self._connect(ni)
        self._neighbours()

    def _add_road(
        self, rid: str, ref: np.ndarray, n: int, width: float, speed: float, a: int | None, b: int | None
    ) -> _Road:
        road = _Road(rid, ref, n, width, speed, a, b)
        for i in range(n):
            off = (i + 0.5) * width
            f = _LaneDraft(f"lane-{len(self.lanes)}", _offset(ref, -off), width, road, speed_limit_mps=speed)
            self.lanes[f.id] = f
            road.fwd.append(f.id)
            g = _LaneDraft(
                f"lane-{len(self.lanes)}", _offset(ref, off)[::-1].copy(), width, road, speed_limit_mps=speed
            )
            self.lanes[g.id] = g
            road.bwd.append(g.id)
        self.roads.append(road)
        if a is not None:
            self.approaches[a].append(_Approach(road, True, _heading_of(ref, 0)))
        if b is not None:
            self.approaches[b].append(_Approach(road, False, _heading_of(ref, -1) + np.pi))
        return road

    def _check_layout(self) -> None:
        """Roads may meet only at their intersections: refuse layouts where carriageways cross."""
        import shapely

        bodies = []
        for r in self.roads:
            s = _arclength(r.ref)
            core = r.ref[(s > 4.0) & (s < s[-1] - 4.0)]
            if len(core) < 2:
                raise _LayoutError(r.id)
            bodies.append(shapely.LineString(core).buffer(r.half_width_m + _PARKING_STRIP_M + 1.0))
        ends = [{r.a, r.b} - {None} for r in self.roads]
        for i in range(len(bodies)):
            for j in range(i + 1, len(bodies)):
                if not ends[i] & ends[j] and bodies[i].intersects(bodies[j]):
                    raise _LayoutError(f"{self.roads[i].id} crosses {self.roads[j].id}")
        for ni, c in enumerate(self.nodes):
            zone = shapely.Point(c).buffer(self.node_radius[ni] - 1.0)
            for r, body, e in zip(self.roads, bodies, ends):
                if ni not in e and body.intersects(zone):
                    raise _LayoutError(f"{r.id} crosses intersection {ni}")

    def _connect(self, ni: int) -> None:
        for p in self.approaches[ni]:
            inc = p.incoming
            options: dict[str, _Approach] = {}
            for q in self.approaches[ni]:
                if q is p:
                    continue
                delta = float(_wrap(q.theta - (p.theta + np.pi)))
                turn = "straight" if abs(delta) < 0.8 else ("left" if delta > 0 else "right")
                options[turn] = q
            pairs: list[tuple[str, str, str]] = []
            if "straight" in options:
                out = options["straight"].outgoing
                pairs += [(lid, out[min(i, len(out) - 1)], "straight") for i, lid in enumerate(inc)]
                if "left" in options:
                    pairs.append((inc[0], options["left"].outgoing[0], "left"))
                if "right" in options:
                    pairs.append((inc[-1], options["right"].outgoing[-1], "right"))
            else:
                half = (len(inc) + 1) // 2
                for turn in ("left", "right"):
                    if turn not in options:
                        continue
                    out = options[turn].outgoing
                    if turn == "left":
                        pairs += [(inc[i], out[min(i, len(out) - 1)], turn) for i in range(half)]
                    else:
                        outer = inc[half:] if len(inc) > 1 else inc
                        pairs += [(lid, out[-1 - min(r, len(out) - 1)], turn) for r, lid in enumerate(reversed(outer))]
            for a_id, b_id, turn in pairs:
                a, b = self.lanes[a_id], self.lanes[b_id]
                cl = _bezier(
                    a.centerline[-1], _heading_of(a.centerline, -1), b.centerline[0], _heading_of(b.centerline, 0)
                )
                speed = min(a.speed_limit_mps, b.speed_limit_mps)
                lane = _LaneDraft(
                    f"lane-{len(self.lanes)}",
                    cl,
                    0.5 * (a.width_m + b.width_m),
                    None,
                    True,
                    speed_limit_mps=speed if turn == "straight" else max(0.6 * speed, 8.0),
                    turn=turn,
                )
                self.lanes[lane.id] = lane
                lane.entry.append(a_id)
                lane.exit.append(b_id)
                a.exit.append(lane.id)
                b.entry.append(lane.id)

    def _neighbours(self) -> None:
        for r in self.roads:
            for group in (r.fwd, r.bwd):
                for i, lid in enumerate(group):
                    lane = self.lanes[lid]
                    lane.left = [group[i - 1]] if i > 0 else []
                    lane.right = [group[i + 1]] if i + 1 < len(group) else []

    # -- map features ---------------------------------------------------------------------------

    def _road_edges(self) -> list[np.ndarray]:
        edges = []
        for r in self.roads:
            hw = r.half_width_m + _PARKING_STRIP_M
            edges += [_offset(r.ref, hw), _offset(r.ref, -hw)]
        for ni, node in enumerate(self.nodes):
            aps = sorted(self.approaches[ni], key=lambda ap: float(_wrap(ap.theta)))
            for k, p in enumerate(aps):
                q = aps[(k + 1) % len(aps)]
                e_p = self._edge_end(p, left=True)
                e_q = self._edge_end(q, left=False)
                edges.append(_bezier(e_p, p.theta + np.pi, e_q, q.theta))
            for p in aps:
                if self.rng.random() < 0.6:
                    self.crosswalks.append(self._crosswalk(ni, p))
        return edges

    def _edge_end(self, ap: _Approach, left: bool) -> np.ndarray:
        """Where the road edge on the given side of the outward direction meets the node zone."""
        hw = ap.road.half_width_m + _PARKING_STRIP_M
        ref = ap.road.ref
        if ap.at_start:
            return _offset(ref, hw if left else -hw)[0]
        return _offset(ref, -hw if left else hw)[-1]

    def _crosswalk(self, ni: int, ap: _Approach) -> np.ndarray:
        u = np.array([math.cos(ap.theta), math.sin(ap.theta)])
        n = np.array([-u[1], u[0]])
        c = self.nodes[ni] + (self.node_radius[ni] - 2.5) * u
        hw = ap.road.half_width_m + _PARKING_STRIP_M
        pts = [c - 1.5 * u - hw * n, c + 1.5 * u - hw * n, c + 1.5 * u + hw * n, c - 1.5 * u + hw * n]
        return np.array(pts + [pts[0]])

    # -- tracks ---------------------------------------------------------------------------------

    def _populate(self) -> Scenario:
        rng, T = self.rng, self.T
        self.edges = self._road_edges()
        self.occ = _Occupancy(T)
        self.tracks: list[Track] = []
        self._ego()
        n_other = max(self.n_vehicles - 1, 0)
        n_parked = round(n_other * self.spec.parked_fraction)
        self._parked(n_parked)
        n_moving = n_other - (len(self.tracks) - 1)
        self._moving(n_moving, ObjectType.VEHICLE, "veh")
        self._moving(int(rng.integers(0, 3)), ObjectType.CYCLIST, "cyc")
        self._pedestrians(self.n_pedestrians)
        return self._freeze()

    def _route(self, first: str, need_m: float, choose) -> list[str]:
        lanes, total = [first], self.lanes[first].length_m
        while total < need_m:
            options = self.lanes[lanes[-1]].exit
            if not options:
                break
            nxt = choose(lanes[-1], options)
            lanes.append(nxt)
            total += self.lanes[nxt].length_m
        return lanes

    def _track(
        self, kind: ObjectType, tid: str, x, y, h, valid, length_m: float, width_m: float, moving: bool
    ) -> Track:
        dt = self.spec.dt_s
        if moving:
            vx, vy = _velocity(x, valid, dt), _velocity(y, valid, dt)
        else:
            vx, vy = np.zeros(self.T), np.zeros(self.T)
        z = lambda a: np.where(valid, a, 0.0)
        return Track(
            tid,
            kind,
            z(x),
            z(y),
            z(_wrap(h)),
            z(vx),
            z(vy),
            valid,
            z(np.full(self.T, length_m)),
            z(np.full(self.T, width_m)),
        )

    def _ego(self) -> None:
        rng, T, dt = self.rng, self.T, self.spec.dt_s
        road = self.ego_road
        k = {"left": 0, "right": road.n_lanes - 1}.get(self.ego_turn, int(rng.integers(0, road.n_lanes)))
        first_node = [True]

        def choose(cur: str, options: list[str]) -> str:
            want = self.ego_turn if first_node[0] else "straight"
            if self.lanes[cur].is_intersection:
                return options[0]
            first_node[0] = False
            match = (
                [o for o in options if self.lanes[o].turn == want]
                or [o for o in options if self.lanes[o].turn == "straight"]
                or options
            )
            return match[0]

        D = self.ego_length_m
        lanes = self._route(road.fwd[k], self.ego_offset_m + 1.2 * D + 30.0, choose)
        path = _Path.of(lanes, self.lanes)
        path = _crop(path, self.ego_offset_m)
        start_frac = float(rng.uniform(0.3, 0.9)) if rng.random() < 0.25 else 1.0
        t_end = self.t_s[-1:]
        lo, hi = 0.5, 24.0
        for _ in range(30):
            v_c = 0.5 * (lo + hi)
            v = _speed_limits(path.s, path.kappa, v_c, start_frac * v_c)
            reached = _arc_over_time(path.s, v, t_end)[0]
            if not np.isfinite(reached) or reached > D:
                hi = v_c
            else:
                lo = v_c
        v = _speed_limits(path.s, path.kappa, lo, start_frac * lo)
        s_t = _arc_over_time(path.s, v, self.t_s)
        s_t = np.where(np.isfinite(s_t), s_t, path.length_m)
        x, y, h = path.sample(s_t)
        length_m, width_m = float(rng.uniform(4.6, 5.1)), float(rng.uniform(1.9, 2.1))
        valid = np.ones(T, bool)
        self.ego_path = path
        self.tracks.append(self._track(ObjectType.VEHICLE, "ego", x, y, h, valid, length_m, width_m, True))
        self.occ.add(x, y, h, length_m, width_m, valid)
        v_max = float(np.hypot(np.diff(x), np.diff(y)).max() / dt)
        for lid in lanes:  # the logged ego keeps (about) to the limit, as a real log's SDC does
            lane = self.lanes[lid]
            lane.speed_limit_mps = max(lane.speed_limit_mps, min(round(v_max + 0.5, 1), 22.0))

    def _parked(self, count: int) -> None:
        rng, T = self.rng, self.T
        slots = []
        for r in self.roads:
            for side in (1, -1):
                strip = _offset(r.ref, side * (r.half_width_m + 0.5 * _PARKING_STRIP_M))
                s = _arclength(strip)
                lo = 6.0 if r.a is not None else 2.0
                hi = s[-1] - (6.0 if r.b is not None else 2.0)
                pos = lo + float(rng.uniform(0.0, 3.0))
                while True:
                    length_m = float(rng.uniform(4.0, 5.3)) if rng.random() > 0.05 else float(rng.uniform(5.5, 7.5))
                    if pos + length_m > hi:
                        break
                    slots.append((strip, s, side, pos + 0.5 * length_m, length_m))
                    pos += length_m + float(rng.uniform(0.8, 5.0))
        order = rng.permutation(len(slots))
        placed = 0
        for j in order:
            if placed >= count:
                break
            strip, s, side, sc, length_m = slots[j]
            width_m = float(rng.uniform(1.75, 2.05)) if length_m < 5.4 else float(rng.uniform(2.1, 2.4))
            x0, y0 = np.interp(sc, s, strip[:, 0]), np.interp(sc, s, strip[:, 1])
            i = int(np.searchsorted(s, sc).clip(1, len(s) - 1))
            d = strip[i] - strip[i - 1]
            h0 = math.atan2(d[1], d[0]) + (np.pi if side > 0 else 0.0) + float(rng.normal(0, 0.03))
            if rng.random() < 0.08:
                h0 += np.pi
            x, y, h = np.full(T, x0), np.full(T, y0), np.full(T, h0)
            valid = self._validity(0.1)
            if valid.sum() < 5:
                continue
            if self.occ.conflicts(x, y, h, length_m, width_m, valid):
                continue
            self.occ.add(x, y, h, length_m, width_m, valid)
            self.tracks.append(
                self._track(ObjectType.VEHICLE, f"veh-{len(self.tracks):03d}", x, y, h, valid, length_m, width_m, False)
            )
            placed += 1

    def _validity(self, p_cut: float) -> np.ndarray:
        """Real logs lose objects: a late start or an early end (occlusion, leaving sensor range)."""
        valid = np.ones(self.T, bool)
        if self.rng.random() < p_cut:
            valid[: int(self.rng.integers(3, self.T // 2))] = False
        if self.rng.random() < p_cut:
            valid[self.T - int(self.rng.integers(3, self.T // 2)) :] = False
        return valid

    def _moving(self, count: int, kind: ObjectType, prefix: str) -> None:
        rng, T = self.rng, self.T
        road_lanes = [lid for lid, l in self.lanes.items() if not l.is_intersection]
        if kind is ObjectType.CYCLIST:
            road_lanes = [lid for lid in road_lanes if lid in {g[-1] for r in self.roads for g in (r.fwd, r.bwd)}]
        weights = np.array([self.lanes[lid].length_m for lid in road_lanes])
        weights /= weights.sum()
        flow: dict[tuple[str, bool], float] = {}
        placed, tries = 0, 0
        while placed < count and tries < 6 * count + 10:
            tries += 1
            first = road_lanes[int(rng.choice(len(road_lanes), p=weights))]
            lane = self.lanes[first]
            key = (lane.road.id if lane.road else "", first in (lane.road.fwd if lane.road else ()))
            if key not in flow:
                flow[key] = float(rng.uniform(0.55, 0.9))
            if kind is ObjectType.CYCLIST:
                v_c = float(rng.uniform(3.0, 6.0))
                length_m, width_m = float(rng.uniform(1.6, 1.9)), float(rng.uniform(0.6, 0.8))
            else:
                stopped = rng.random() < 0.08
                v_c = 0.0 if stopped else lane.speed_limit_mps * flow[key] * float(1 + rng.normal(0, 0.03))
                big = rng.random() < 0.05
                length_m = float(rng.uniform(7.0, 11.0)) if big else float(rng.uniform(4.0, 5.3))
                width_m = float(rng.uniform(2.3, 2.6)) if big else float(rng.uniform(1.75, 2.05))
            lead_in = 40.0 if not lane.entry and v_c > 0 else 0.0
            s0 = float(rng.uniform(-lead_in + 0.5 * length_m, max(lane.length_m - 0.5 * length_m, 1.0)))
            need = max(s0, 0.0) + v_c * T * self.spec.dt_s + 10.0
            lanes = self._route(first, need, lambda cur, opts: opts[int(rng.integers(len(opts)))])
            path = _Path.of(lanes, self.lanes)
            if lead_in > 0:
                path = _extend_back(path, lead_in)
            s_start = s0 + lead_in
            if v_c > 0:
                sub = _crop(path, s_start)
                v = _speed_limits(sub.s, sub.kappa, v_c, v_c * float(rng.uniform(0.8, 1.0)))
                s_t = _arc_over_time(sub.s, v, self.t_s) + s_start
            else:
                s_t = np.full(T, s_start)
            valid = self._validity(0.12) & np.isfinite(s_t) & (s_t >= lead_in + 0.5 * length_m)
            if valid.sum() < 5:
                continue
            x, y, h = path.sample(s_t)
            if self.occ.conflicts(x, y, h, length_m, width_m, valid):
                continue
            self.occ.add(x, y, h, length_m, width_m, valid)
            self.tracks.append(
                self._track(kind, f"{prefix}-{len(self.tracks):03d}", x, y, h, valid, length_m, width_m, v_c > 0)
            )
            placed += 1

    def _pedestrians(self, count: int) -> None:
        rng, T, dt = self.rng, self.T, self.spec.dt_s
        walks = []
        for r in self.roads:
            for side in (1, -1):
                walk = _offset(r.ref, side * (r.half_width_m + _PARKING_STRIP_M + _SIDEWALK_OFFSET_M))
                walks.append(walk)
        weights = np.array([_arclength(w)[-1] for w in walks])
        weights /= weights.sum()
        placed, tries = 0, 0
        while placed < count and tries < 6 * count + 10:
            tries += 1
            if self.crosswalks and rng.random() < 0.2:
                cw = self.crosswalks[int(rng.integers(len(self.crosswalks)))]
                a, b = 0.5 * (cw[0] + cw[1]), 0.5 * (cw[2] + cw[3])
                u = (b - a) / np.linalg.norm(b - a)
                a, b = a - 1.5 * u, b + 1.5 * u  # from sidewalk to sidewalk
                walk = _resample(np.stack([a, b]) if rng.random() < 0.5 else np.stack([b, a]))
                s0 = 0.0
                t0 = int(rng.integers(0, T // 2))
            else:
                walk = walks[int(rng.choice(len(walks), p=weights))]
                if rng.random() < 0.5:
                    walk = walk[::-1].copy()
                s0 = float(rng.uniform(0.0, _arclength(walk)[-1]))
                t0 = 0
            s = _arclength(walk)
            speed = 0.0 if (t0 == 0 and rng.random() < 0.25) else float(rng.uniform(0.8, 1.6))
            tt = np.clip(np.arange(T) - t0, 0, None) * dt
            s_t = s0 + speed * tt + (0.05 * np.sin(tt * rng.uniform(1.0, 2.0)) if speed > 0 else 0.0)
            valid = self._validity(0.25) & (np.arange(T) >= t0) & (s_t <= s[-1]) & (s_t >= 0.0)
            if valid.sum() < 5:
                continue
            sc = np.clip(s_t, 0.0, s[-1])
            x, y = np.interp(sc, s, walk[:, 0]), np.interp(sc, s, walk[:, 1])
            t = _tangents(walk)
            h_path = np.interp(sc, s, np.unwrap(np.arctan2(t[:, 1], t[:, 0])))
            h = h_path if speed > 0 else np.full(T, float(rng.uniform(-np.pi, np.pi)))
            size = float(rng.uniform(0.5, 0.7))
            if self.occ.conflicts(x, y, h, size, size, valid):
                continue
            self.tracks.append(
                self._track(ObjectType.PEDESTRIAN, f"ped-{len(self.tracks):03d}", x, y, h, valid, size, size, speed > 0)
            )
            placed += 1

    def _freeze(self) -> Scenario:
        spec = self.spec
        lanes = []
        for d in self.lanes.values():
            width = np.full(len(d.centerline), d.width_m)
            polygon = None
            if spec.lane_polygons and not d.is_intersection:
                left = _offset(d.centerline, 0.5 * d.width_m)
                right = _offset(d.centerline, -0.5 * d.width_m)
                polygon = np.concatenate([left, right[::-1]])
            lanes.append(
                Lane(
                    d.id,
                    d.centerline,
                    width,
                    float(d.speed_limit_mps),
                    LaneType.SURFACE_STREET,
                    tuple(d.entry),
                    tuple(d.exit),
                    tuple(d.left),
                    tuple(d.right),
                    d.is_intersection,
                    polygon,
                    True,
                )
            )
        lines = []
        for r in self.roads:
            lines.append(Polyline(f"line-{len(lines)}", "ROAD_LINE_SOLID_DOUBLE_YELLOW", r.ref))
            for i in range(1, r.n_lanes):
                for side in (1, -1):
                    lines.append(
                        Polyline(
                            f"line-{len(lines)}",
                            "ROAD_LINE_BROKEN_SINGLE_WHITE",
                            _offset(r.ref, side * i * r.lane_width_m),
                        )
                    )
        edges = tuple(Polyline(f"edge-{i}", "ROAD_EDGE_BOUNDARY", e) for i, e in enumerate(self.edges))
        crosswalks = tuple(Polyline(f"crosswalk-{i}", "CROSSWALK", c) for i, c in enumerate(self.crosswalks))
        return Scenario(
            scenario_id=self.scenario_id,
            dataset=spec.dataset,
            dt_s=spec.dt_s,
            map=MapData(tuple(lanes), edges, tuple(lines), crosswalks),
            tracks=tuple(self.tracks),
            ego_id="ego",
            metadata={
                "generator": "srpl_sumo.scenario.synthetic",
                "generator_version": GENERATOR_VERSION,
                "flavour": spec.name,
                "seed": self.seed,
                "index": self.index,
                "planned_ego_crossing": bool(self.crosses),
                "ego_turn": self.ego_turn,
            },
        )


def _velocity(a: np.ndarray, valid: np.ndarray, dt: float) -> np.ndarray:
    """Central differences over valid samples, one-sided at validity boundaries (0 when isolated)."""
    d = np.diff(a) / dt
    pair = valid[1:] & valid[:-1]
    fwd = np.concatenate([np.where(pair, d, np.nan), [np.nan]])
    bwd = np.concatenate([[np.nan], np.where(pair, d, np.nan)])
    both = np.stack([fwd, bwd])
    n = np.isfinite(both).sum(axis=0)
    return np.where(n > 0, np.nansum(both, axis=0) / np.maximum(n, 1), 0.0)


def _crop(path: _Path, s_from: float) -> _Path:
    """The part of a path from arc length `s_from` on (first point interpolated)."""
    s_from = float(np.clip(s_from, 0.0, path.length_m - 1e-3))
    i = int(np.searchsorted(path.s, s_from, side="right"))
    p0 = [np.interp(s_from, path.s, path.xy[:, 0]), np.interp(s_from, path.s, path.xy[:, 1])]
    xy = np.concatenate([[p0], path.xy[i:]])
    s = np.concatenate([[0.0], path.s[i:] - s_from])
    heading = np.concatenate([[np.interp(s_from, path.s, path.heading)], path.heading[i:]])
    kappa = np.concatenate([[path.kappa[i - 1]], path.kappa[i:]])
    if s[1] - s[0] < 1e-6:
        xy, s, heading, kappa = xy[1:], s[1:], heading[1:], kappa[1:]
    return _Path(path.lanes, xy, s, heading, kappa)


def _extend_back(path: _Path, length_m: float) -> _Path:
    """Prepend a straight run-in, so a vehicle can enter the map at a road's open end."""
    h = path.heading[0]
    n = round(length_m / _DS_M)
    back = path.xy[0] - np.outer(np.arange(n, 0, -1) * (length_m / n), [math.cos(h), math.sin(h)])
    s_back = np.arange(n) * (length_m / n)
    return _Path(
        path.lanes,
        np.concatenate([back, path.xy]),
        np.concatenate([s_back, path.s + length_m]),
        np.concatenate([np.full(n, h), path.heading]),
        np.concatenate([np.zeros(n), path.kappa]),
    )
