"""The objects of a scenario on a drawn layout: the ego, parked and moving vehicles, cyclists, pedestrians.

Every candidate is tested against everything accepted so far (`Occupancy`) and rejected on overlap.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ...utils.geometry import wrap_angle
from ..model import ObjectType, Track
from .layout import Layout
from .network import LaneDraft
from .occupancy import Occupancy
from .paths import Path, arc_over_time, arclength, offset, resample, speed_profile, tangents, velocity
from .spec import PARAMS, FlavourSpec

P = PARAMS


class TrackBuilder:
    """Places the objects of one scenario in the order the generator's random stream expects."""

    def __init__(self, spec: FlavourSpec, rng: np.random.Generator, layout: Layout) -> None:
        self.spec, self.rng, self.layout = spec, rng, layout
        self.net = layout.network
        self.lanes: dict[str, LaneDraft] = layout.network.lanes
        self.T = spec.num_steps
        self.t_s = np.arange(self.T) * spec.dt_s
        self.occ = Occupancy(self.T)
        self.tracks: list[Track] = []

    def _route(self, first: str, need_m: float, choose: Callable[[str, list[str]], str]) -> list[str]:
        """Lanes from `first` on, each next one picked by `choose(current, exits)`, until `need_m` long."""
        lanes, total = [first], self.lanes[first].length_m
        while total < need_m:
            options = self.lanes[lanes[-1]].exit
            if not options:
                break
            nxt = choose(lanes[-1], options)
            lanes.append(nxt)
            total += self.lanes[nxt].length_m
        return lanes

    def _accept(self, kind: ObjectType, prefix: str, x, y, h, valid, length_m: float, width_m: float,
                moving: bool, occupy: bool = True) -> bool:
        """Add the candidate unless it overlaps an accepted object (`occupy`: later ones must avoid it)."""
        if self.occ.conflicts(x, y, h, length_m, width_m, valid):
            return False
        if occupy:
            self.occ.add(x, y, h, length_m, width_m, valid)
        tid = prefix if prefix == "ego" else f"{prefix}-{len(self.tracks):03d}"
        self.tracks.append(self._track(kind, tid, x, y, h, valid, length_m, width_m, moving))
        return True

    def _track(self, kind: ObjectType, tid: str, x, y, h, valid, length_m: float, width_m: float,
               moving: bool) -> Track:
        dt = self.spec.dt_s
        if moving:
            vx, vy = velocity(x, valid, dt), velocity(y, valid, dt)
        else:
            vx, vy = np.zeros(self.T), np.zeros(self.T)
        z = lambda a: np.where(valid, a, 0.0)
        full = lambda v: z(np.full(self.T, v))
        return Track(tid, kind, z(x), z(y), z(wrap_angle(h)), z(vx), z(vy), valid, full(length_m), full(width_m))

    def _validity(self, p_cut: float) -> np.ndarray:
        """Real logs lose objects: a late start or an early end (occlusion, leaving sensor range)."""
        valid, lo = np.ones(self.T, bool), P.validity_cut_min_steps
        if self.rng.random() < p_cut:
            valid[: int(self.rng.integers(lo, self.T // 2))] = False
        if self.rng.random() < p_cut:
            valid[self.T - int(self.rng.integers(lo, self.T // 2)) :] = False
        return valid

    # -- the ego ------------------------------------------------------------------------------------

    def ego(self, length_m_target: float) -> None:
        """The logged ego: a lane route through the planned turn, at the cruise speed that covers
        `length_m_target` in the scenario's duration (a quarter of egos start slower)."""
        rng = self.rng
        lanes = self._ego_route(length_m_target)
        path = Path.of(lanes, self.lanes).crop(self.layout.ego_offset_m)
        slow = rng.random() < P.ego_slow_start_probability
        start_frac = float(rng.uniform(*P.ego_slow_start_fraction_range)) if slow else 1.0
        v_c = self._cruise_speed(path, start_frac, length_m_target)
        s_t = arc_over_time(path.s, speed_profile(path.s, path.kappa, v_c, start_frac * v_c), self.t_s)
        s_t = np.where(np.isfinite(s_t), s_t, path.length_m)
        x, y, h = path.sample(s_t)
        length_m, width_m = float(rng.uniform(*P.ego_length_range_m)), float(rng.uniform(*P.ego_width_range_m))
        valid = np.ones(self.T, bool)
        self.tracks.append(self._track(ObjectType.VEHICLE, "ego", x, y, h, valid, length_m, width_m, True))
        self.occ.add(x, y, h, length_m, width_m, valid)
        v_max = float(np.hypot(np.diff(x), np.diff(y)).max() / self.spec.dt_s)
        limit = min(round(v_max + P.ego_limit_margin_mps, 1), P.ego_limit_max_mps)
        for lid in lanes:  # the logged ego keeps (about) to the limit, as a real log's SDC does
            lane = self.lanes[lid]
            lane.speed_limit_mps = max(lane.speed_limit_mps, limit)

    def _ego_route(self, length_m_target: float) -> list[str]:
        """From the ego's start lane (innermost to turn left, outermost to turn right) through its turn at
        the first node, straight on after it."""
        road, turn = self.layout.ego_road, self.layout.ego_turn
        k = {"left": 0, "right": road.n_lanes - 1}.get(turn, int(self.rng.integers(0, road.n_lanes)))
        first_node = [True]

        def choose(cur: str, options: list[str]) -> str:
            want = turn if first_node[0] else "straight"
            if self.lanes[cur].is_intersection:
                return options[0]
            first_node[0] = False
            match = (
                [o for o in options if self.lanes[o].turn == want]
                or [o for o in options if self.lanes[o].turn == "straight"]
                or options
            )
            return match[0]

        need = self.layout.ego_offset_m + P.ego_route_extra_factor * length_m_target + P.ego_route_extra_m
        return self._route(road.fwd[k], need, choose)

    def _cruise_speed(self, path: Path, start_frac: float, length_m_target: float) -> float:
        """Bisection for the cruise speed whose profile reaches (at most) `length_m_target` at the last step."""
        lo, hi = P.ego_cruise_search_mps
        t_end = self.t_s[-1:]
        for _ in range(P.ego_cruise_search_iterations):
            v_c = 0.5 * (lo + hi)
            reached = arc_over_time(path.s, speed_profile(path.s, path.kappa, v_c, start_frac * v_c), t_end)[0]
            if not np.isfinite(reached) or reached > length_m_target:
                hi = v_c
            else:
                lo = v_c
        return lo

    # -- vehicles -----------------------------------------------------------------------------------

    def parked(self, count: int) -> None:
        """Up to `count` cars standing in the kerbside strips, in random slots along every road side."""
        rng, placed = self.rng, 0
        slots = self._parking_slots()
        for j in rng.permutation(len(slots)):
            if placed >= count:
                break
            strip, s, side, sc, length_m = slots[j]
            small = length_m < P.parked_long_min_length_m
            width_m = float(rng.uniform(*(P.car_width_range_m if small else P.parked_long_width_range_m)))
            x0, y0 = np.interp(sc, s, strip[:, 0]), np.interp(sc, s, strip[:, 1])
            i = int(np.searchsorted(s, sc).clip(1, len(s) - 1))
            d = strip[i] - strip[i - 1]
            facing = math.atan2(d[1], d[0]) + (np.pi if side > 0 else 0.0)  # with the traffic on its side
            h0 = facing + float(rng.normal(0, P.parked_heading_sigma_rad))
            if rng.random() < P.parked_reversed_probability:
                h0 += np.pi
            x, y, h = np.full(self.T, x0), np.full(self.T, y0), np.full(self.T, h0)
            valid = self._validity(P.parked_cut_probability)
            if valid.sum() < P.min_valid_steps:
                continue
            placed += self._accept(ObjectType.VEHICLE, "veh", x, y, h, valid, length_m, width_m, False)

    def _parking_slots(self) -> list[tuple[np.ndarray, np.ndarray, int, float, float]]:
        """(strip, its arc length, side, slot centre, car length) of back-to-back slots with random gaps."""
        rng, slots = self.rng, []
        for r in self.net.roads:
            for side in (1, -1):
                strip = offset(r.ref, side * (r.half_width_m + 0.5 * P.parking_strip_m))
                s = arclength(strip)
                lo = P.parked_node_clearance_m if r.a is not None else P.parked_open_end_clearance_m
                hi = s[-1] - (P.parked_node_clearance_m if r.b is not None else P.parked_open_end_clearance_m)
                pos = lo + float(rng.uniform(0.0, P.parked_first_jitter_m))
                while True:
                    long = rng.random() <= P.parked_long_probability
                    length_m = float(rng.uniform(*(P.parked_long_length_range_m if long else P.car_length_range_m)))
                    if pos + length_m > hi:
                        break
                    slots.append((strip, s, side, pos + 0.5 * length_m, length_m))
                    pos += length_m + float(rng.uniform(*P.parked_gap_range_m))
        return slots

    def moving(self, count: int, kind: ObjectType, prefix: str) -> None:
        """Up to `count` vehicles (or cyclists, on the outermost lanes) following random lane routes at
        their road direction's flow speed; those starting at an open road end drive in from beyond it."""
        rng, T = self.rng, self.T
        road_lanes = [lid for lid, lane in self.lanes.items() if not lane.is_intersection]
        if kind is ObjectType.CYCLIST:
            outermost = {g[-1] for r in self.net.roads for g in (r.fwd, r.bwd)}
            road_lanes = [lid for lid in road_lanes if lid in outermost]
        weights = np.array([self.lanes[lid].length_m for lid in road_lanes])
        weights /= weights.sum()
        flow: dict[tuple[str, bool], float] = {}
        placed, tries = 0, 0
        while placed < count and tries < P.moving_tries_per_object * count + P.moving_tries_extra:
            tries += 1
            first = road_lanes[int(rng.choice(len(road_lanes), p=weights))]
            lane = self.lanes[first]
            key = (lane.road.id if lane.road else "", first in (lane.road.fwd if lane.road else ()))
            if key not in flow:
                flow[key] = float(rng.uniform(*P.flow_speed_factor_range))
            v_c, length_m, width_m = self._mover(kind, lane.speed_limit_mps * flow[key])
            lead_in = P.lead_in_m if not lane.entry and v_c > 0 else 0.0
            s0 = float(rng.uniform(-lead_in + 0.5 * length_m, max(lane.length_m - 0.5 * length_m, 1.0)))
            need = max(s0, 0.0) + v_c * T * self.spec.dt_s + P.route_margin_m
            path = Path.of(self._route(first, need, lambda cur, opts: opts[int(rng.integers(len(opts)))]), self.lanes)
            if lead_in > 0:
                path = path.extend_back(lead_in)
            s_t = self._arc_over_time(path, s0 + lead_in, v_c)
            valid = self._validity(P.moving_cut_probability) & np.isfinite(s_t) & (s_t >= lead_in + 0.5 * length_m)
            if valid.sum() < P.min_valid_steps:
                continue
            x, y, h = path.sample(s_t)
            placed += self._accept(kind, prefix, x, y, h, valid, length_m, width_m, v_c > 0)

    def _mover(self, kind: ObjectType, flow_speed_mps: float) -> tuple[float, float, float]:
        """Cruise speed, length and width of a moving candidate (a few vehicles stand, a few are big)."""
        rng = self.rng
        if kind is ObjectType.CYCLIST:
            v_c = float(rng.uniform(*P.cyclist_speed_range_mps))
            return v_c, float(rng.uniform(*P.cyclist_length_range_m)), float(rng.uniform(*P.cyclist_width_range_m))
        stopped = rng.random() < P.stopped_probability
        v_c = 0.0 if stopped else flow_speed_mps * float(1 + rng.normal(0, P.speed_sigma_factor))
        big = rng.random() < P.big_vehicle_probability
        length_m = float(rng.uniform(*(P.big_length_range_m if big else P.car_length_range_m)))
        width_m = float(rng.uniform(*(P.big_width_range_m if big else P.car_width_range_m)))
        return v_c, length_m, width_m

    def _arc_over_time(self, path: Path, s_start: float, v_c: float) -> np.ndarray:
        if v_c <= 0:
            return np.full(self.T, s_start)
        sub = path.crop(s_start)
        v = speed_profile(sub.s, sub.kappa, v_c, v_c * float(self.rng.uniform(*P.start_speed_factor_range)))
        return arc_over_time(sub.s, v, self.t_s) + s_start

    # -- pedestrians --------------------------------------------------------------------------------

    def pedestrians(self, count: int) -> None:
        """Up to `count` pedestrians walking (or standing) on the sidewalks, some crossing at crosswalks.
        They avoid everything accepted before them but not each other (they do not occupy)."""
        rng, T = self.rng, self.T
        walks = [offset(r.ref, side * (r.kerb_m + P.sidewalk_offset_m)) for r in self.net.roads for side in (1, -1)]
        weights = np.array([arclength(w)[-1] for w in walks])
        weights /= weights.sum()
        placed, tries = 0, 0
        while placed < count and tries < P.moving_tries_per_object * count + P.moving_tries_extra:
            tries += 1
            if self.net.crosswalks and rng.random() < P.crosswalk_walker_probability:
                walk, s0, t0 = self._crossing_walk()
            else:
                walk = walks[int(rng.choice(len(walks), p=weights))]
                if rng.random() < P.reverse_walk_probability:
                    walk = walk[::-1].copy()
                s0, t0 = float(rng.uniform(0.0, arclength(walk)[-1])), 0
            s = arclength(walk)
            standing = t0 == 0 and rng.random() < P.standing_probability
            speed = 0.0 if standing else float(rng.uniform(*P.walk_speed_range_mps))
            tt = np.clip(np.arange(T) - t0, 0, None) * self.spec.dt_s
            s_t = s0 + speed * tt + (P.sway_m * np.sin(tt * rng.uniform(*P.sway_rate_range)) if speed > 0 else 0.0)
            valid = self._validity(P.pedestrian_cut_probability) & (np.arange(T) >= t0) & (s_t <= s[-1]) & (s_t >= 0.0)
            if valid.sum() < P.min_valid_steps:
                continue
            sc = np.clip(s_t, 0.0, s[-1])
            x, y = np.interp(sc, s, walk[:, 0]), np.interp(sc, s, walk[:, 1])
            t = tangents(walk)
            h_path = np.interp(sc, s, np.unwrap(np.arctan2(t[:, 1], t[:, 0])))
            h = h_path if speed > 0 else np.full(T, float(rng.uniform(-np.pi, np.pi)))
            size = float(rng.uniform(*P.pedestrian_size_range_m))
            placed += self._accept(ObjectType.PEDESTRIAN, "ped", x, y, h, valid, size, size, speed > 0, occupy=False)

    def _crossing_walk(self) -> tuple[np.ndarray, float, int]:
        """A walk over a random crosswalk, from sidewalk to sidewalk in a random direction, starting at a
        random step of the first half."""
        rng = self.rng
        cw = self.net.crosswalks[int(rng.integers(len(self.net.crosswalks)))]
        a, b = 0.5 * (cw[0] + cw[1]), 0.5 * (cw[2] + cw[3])
        u = (b - a) / np.linalg.norm(b - a)
        a, b = a - P.crosswalk_overrun_m * u, b + P.crosswalk_overrun_m * u
        walk = resample(np.stack([a, b]) if rng.random() < 0.5 else np.stack([b, a]))
        return walk, 0.0, int(rng.integers(0, self.T // 2))
