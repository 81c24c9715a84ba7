"""The drawn layout: a main road with one or two intersections (nodes) where side roads join, and where
along it the ego starts, so that the ego's path crosses a node or stays clear of them as planned."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .network import Road, RoadNetwork
from .paths import arclength, curve, heading_of, resample
from .spec import PARAMS, FlavourSpec

P = PARAMS
_DS_M = P.centreline_step_m


@dataclass
class Layout:
    """A connected road network and the ego's start on it."""

    network: RoadNetwork
    ego_road: Road
    """The main-road section the ego starts on (it drives its forward lanes)."""
    ego_offset_m: float
    """Arc length of the ego's start along `ego_road`."""
    ego_turn: str
    """'straight', 'left' or 'right' at the first node the ego crosses."""


@dataclass
class _Plan:
    ego_s0: float
    centres: list[float]
    ego_turn: str


def draw_layout(spec: FlavourSpec, rng: np.random.Generator, crosses: bool, ego_length_m: float) -> Layout:
    """One layout draw; raises `LayoutError` when its roads cross away from a node (the caller draws again)."""
    net = RoadNetwork()
    n_main = int(rng.integers(*P.main_lanes_range))
    width = float(rng.uniform(*P.lane_width_range_m))
    lo, hi = spec.speed_limit_range_mps
    main_speed = float(rng.uniform(lo, hi))
    plan = _plan_nodes(spec, rng, crosses, ego_length_m)
    main_ref, main_len = _main_reference(rng, plan, ego_length_m)
    main_ref_s = arclength(main_ref)
    for c in plan.centres:
        net.add_node(main_ref[int(np.searchsorted(main_ref_s, c))].copy(), P.node_radius_m)
    ego_road, ego_offset_m = _main_roads(net, plan, main_ref, main_len, n_main, width, main_speed)
    _side_roads(net, rng, plan, crosses, main_ref, main_ref_s, ego_length_m, (lo, hi))
    net.check_layout()
    for ni in range(len(net.nodes)):
        net.connect(ni)
    net.set_neighbours()
    return Layout(net, ego_road, ego_offset_m, plan.ego_turn)


def _plan_nodes(spec: FlavourSpec, rng: np.random.Generator, crosses: bool, D: float) -> _Plan:
    """Node centres and the ego's start as arc lengths along the main road, and the ego's turn."""
    radius = P.node_radius_m
    ego_s0 = float(rng.uniform(*P.ego_start_range_m))
    centres: list[float] = []
    ego_turn = "straight"
    if crosses:
        c = ego_s0 + max(float(rng.uniform(*P.cross_at_ego_fraction_range)) * D, radius + P.cross_min_clearance_m)
        centres.append(c)
        if D / (spec.num_steps * spec.dt_s) < P.turn_max_mean_speed_mps and rng.random() < P.turn_probability:
            ego_turn = "left" if rng.random() < P.left_turn_probability else "right"
        if rng.random() < P.second_node_probability:
            centres.append(c + float(rng.uniform(*P.second_node_gap_range_m)))
        return _Plan(ego_s0, centres, ego_turn)
    gap = float(rng.uniform(*P.node_gap_range_m)) + P.node_gap_per_ego_m * D + radius
    if rng.random() < P.node_ahead_probability:
        centres.append(ego_s0 + D + gap)
        if rng.random() < P.node_behind_probability and ego_s0 > 0:
            c0 = ego_s0 - float(rng.uniform(*P.node_behind_gap_range_m)) - radius
            if c0 - radius > P.node_behind_min_start_m and centres[0] - c0 > P.node_min_spacing_m:
                centres.insert(0, c0)
    else:
        c0 = float(rng.uniform(*P.node_first_range_m))
        centres.append(c0)
        ego_s0 = c0 + gap
    return _Plan(ego_s0, centres, ego_turn)


def _main_reference(rng: np.random.Generator, plan: _Plan, D: float) -> tuple[np.ndarray, float]:
    """The main road's centre line: gentle curvature bumps, straight within reach of every node, so that
    approaches are straight and opposite."""
    radius = P.node_radius_m
    tail = float(rng.uniform(*P.main_tail_range_m))
    main_len = float(max(plan.ego_s0 + P.ego_route_margin_factor * D + P.ego_route_margin_m,
                         plan.centres[-1] + radius + tail))
    n_pts = round(main_len / _DS_M) + 1
    s_grid = np.arange(n_pts) * _DS_M
    kappa = np.zeros(n_pts)
    for _ in range(int(rng.integers(*P.curve_bumps_range))):
        mu, sig = rng.uniform(0, main_len), rng.uniform(*P.curve_bump_sigma_range_m)
        kappa += rng.uniform(-P.curve_max_per_m, P.curve_max_per_m) * np.exp(-0.5 * ((s_grid - mu) / sig) ** 2)
    for c in plan.centres:
        kappa *= 1.0 - np.exp(-0.5 * ((s_grid - c) / (radius + P.curve_taper_extra_m)) ** 2 * 2.0)
        kappa[np.abs(s_grid - c) < radius + P.curve_flat_extra_m] = 0.0
    h0 = float(rng.uniform(-np.pi, np.pi))
    origin = rng.uniform(*P.origin_range_m, size=2)
    return curve(origin, h0, main_len, kappa), main_len


def _main_roads(net: RoadNetwork, plan: _Plan, main_ref: np.ndarray, main_len: float, n_main: int,
                width: float, speed: float) -> tuple[Road, float]:
    """The main road cut into sections between the nodes; returns the ego's section and its offset on it."""
    radius = P.node_radius_m
    main_ref_s = arclength(main_ref)
    cuts = [0.0]
    for c in plan.centres:
        cuts += [c - radius, c + radius]
    cuts.append(main_len)
    found = None
    for k in range(len(cuts) // 2):
        a_s, b_s = cuts[2 * k], cuts[2 * k + 1]
        sel = (main_ref_s >= a_s - 1e-9) & (main_ref_s <= b_s + 1e-9)
        a = k - 1 if k > 0 else None
        b = k if k < len(plan.centres) else None
        road = net.add_road(f"main-{k}", resample(main_ref[sel]), n_main, width, speed, a, b)
        if a_s <= plan.ego_s0 < b_s:
            found = (road, plan.ego_s0 - a_s)
    return found


def _side_roads(net: RoadNetwork, rng: np.random.Generator, plan: _Plan, crosses: bool, main_ref: np.ndarray,
                main_ref_s: np.ndarray, D: float, speed_range: tuple[float, float]) -> None:
    """One or two side roads at every node, leaving it at about a right angle to the main road; the road
    the ego turns into is long enough for the rest of its path."""
    turn_side = 1 if plan.ego_turn == "left" else -1
    for ni, c in enumerate(plan.centres):
        h_main = heading_of(main_ref, int(np.searchsorted(main_ref_s, c)))
        four_way = rng.random() < P.four_way_probability
        sides = [1, -1] if four_way else [int(rng.choice([1, -1]))]
        ego_turns_here = crosses and ni == 0 and plan.ego_turn != "straight"
        if ego_turns_here and turn_side not in sides:
            sides = [turn_side]
        for side in sides:
            theta = h_main + side * (np.pi / 2 + rng.uniform(-P.side_angle_jitter_rad, P.side_angle_jitter_rad))
            length = float(rng.uniform(*P.side_length_range_m))
            if ego_turns_here and side == turn_side:
                length = max(length, D + P.side_turn_extra_m)
            multilane = rng.random() < P.side_multilane_probability
            n_side = int(rng.integers(*P.side_lanes_range)) if multilane else P.side_lanes_default
            side_kappa = np.zeros(round(length / _DS_M) + 1)
            side_kappa[P.side_straight_points:] = rng.uniform(-P.side_bend_max_per_m, P.side_bend_max_per_m)
            start = net.nodes[ni] + P.node_radius_m * np.array([math.cos(theta), math.sin(theta)])
            ref = curve(start, float(theta), length, side_kappa)
            lane_width = float(rng.uniform(*P.lane_width_range_m))
            net.add_road(f"side-{len(net.roads)}", ref, n_side, lane_width, float(rng.uniform(*speed_range)), ni, None)
