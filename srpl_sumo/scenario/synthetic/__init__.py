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

Modules, in the order a scenario is made: `spec` (flavours and every drawn range), `layout` (main
road, nodes, side roads), `network` (lanes, connections, map features), `tracks` (objects, tested
against `occupancy`), with `paths` (polylines and speed profiles) under them all.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import ObjectType, Scenario
from .layout import draw_layout
from .network import LayoutError
from .spec import FLAVOUR_SPECS, FLAVOURS, GENERATOR_VERSION, PARAMS, FlavourSpec, SyntheticParams
from .tracks import TrackBuilder

__all__ = ["FLAVOURS", "FLAVOUR_SPECS", "GENERATOR_VERSION", "PARAMS", "FlavourSpec", "SyntheticParams",
           "generate_scenario", "generate_set"]

_LAYOUT_DRAWS = 20

# Weyl sequences frac(u0 + i * alpha) with rationally independent alphas: per-target quantiles
_ALPHAS = {
    name: math.sqrt(p) % 1.0
    for name, p in (("cross", 2), ("ego_len", 3), ("vehicles", 5), ("pedestrians", 7), ("layout", 11))
}


def generate_set(flavour: str, count: int, seed: int) -> list[Scenario]:
    """`count` scenarios of one flavour; scenario i equals `generate_scenario(flavour, seed, index=i)`."""
    if count < 0:
        raise ValueError(f"generate_set.count: must be >= 0, got {count!r}")
    return [generate_scenario(flavour, seed, index=i) for i in range(count)]


def generate_scenario(flavour: str, seed: int, *, index: int = 0) -> Scenario:
    """One deterministic scenario; `index` is its position in a set (it sets the target quantiles)."""
    spec = _spec(flavour)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"generate_scenario.seed: must be a non-negative integer, got {seed!r}")
    if index < 0:
        raise ValueError(f"generate_scenario.index: must be >= 0, got {index!r}")
    u0 = np.random.default_rng([int(seed), 7919]).random(len(_ALPHAS))
    q = {name: (u + index * a) % 1.0 for (name, a), u in zip(_ALPHAS.items(), u0)}
    rng = np.random.default_rng([int(seed), int(index), FLAVOURS.index(flavour)])
    return _build(spec, rng, q, f"synth-{flavour}-{index:06d}-s{int(seed)}", int(seed), index)


def _spec(flavour: str) -> FlavourSpec:
    try:
        return FLAVOUR_SPECS[flavour]
    except KeyError:
        raise ValueError(f"generate_scenario.flavour: must be one of {', '.join(FLAVOURS)}, got {flavour!r}") from None


def _build(spec: FlavourSpec, rng: np.random.Generator, q: dict[str, float], scenario_id: str, seed: int,
           index: int) -> Scenario:
    """Layout (drawn again while its roads cross), map features, then the objects in a fixed order."""
    P = PARAMS
    crosses = q["cross"] < spec.intersection_ratio
    ego_length_m = spec.ego_track_length_mean_m * (P.ego_length_factor_min + P.ego_length_factor_span * q["ego_len"])
    n_vehicles = round(spec.vehicles_mean * (P.vehicles_factor_min + P.vehicles_factor_span * q["vehicles"]))
    pedestrians_factor = P.pedestrians_factor_min + P.pedestrians_factor_span * q["pedestrians"]
    n_pedestrians = round(spec.pedestrians_mean * pedestrians_factor)
    for _ in range(_LAYOUT_DRAWS):
        try:
            layout = draw_layout(spec, rng, crosses, ego_length_m)
            break
        except LayoutError:
            continue
    else:  # pragma: no cover - 20 crossing layouts in a row would be a generator bug
        raise RuntimeError(f"{scenario_id}: no valid road layout in {_LAYOUT_DRAWS} draws")
    layout.network.add_map_features(rng)
    objects = TrackBuilder(spec, rng, layout)
    objects.ego(ego_length_m)
    n_other = max(n_vehicles - 1, 0)
    objects.parked(round(n_other * spec.parked_fraction))
    objects.moving(n_other - (len(objects.tracks) - 1), ObjectType.VEHICLE, "veh")
    objects.moving(int(rng.integers(*P.cyclists_count_range)), ObjectType.CYCLIST, "cyc")
    objects.pedestrians(n_pedestrians)
    return Scenario(
        scenario_id=scenario_id,
        dataset=spec.dataset,
        dt_s=spec.dt_s,
        map=layout.network.to_map(spec.lane_polygons),
        tracks=tuple(objects.tracks),
        ego_id="ego",
        metadata={
            "generator": "srpl_sumo.scenario.synthetic",
            "generator_version": GENERATOR_VERSION,
            "flavour": spec.name,
            "seed": seed,
            "index": index,
            "planned_ego_crossing": bool(crosses),
            "ego_turn": layout.ego_turn,
        },
    )
