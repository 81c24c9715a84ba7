"""What a synthetic set aims at (per flavour) and the ranges the generator draws from (one frozen set)."""

from __future__ import annotations

from dataclasses import dataclass

from ...utils.checks import require

GENERATOR_VERSION = 1
FLAVOURS = ("womd-like", "nuplan-like")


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
        owner = type(self).__name__
        require(self.num_steps >= 10, owner, "num_steps", "must be >= 10", self.num_steps)
        require(0.0 <= self.intersection_ratio <= 1.0, owner, "intersection_ratio", "must be in [0, 1]",
                self.intersection_ratio)
        require(0.0 <= self.parked_fraction < 1.0, owner, "parked_fraction", "must be in [0, 1)", self.parked_fraction)
        lo, hi = self.speed_limit_range_mps
        require(0.0 < lo <= hi, owner, "speed_limit_range_mps", "must be 0 < lo <= hi", self.speed_limit_range_mps)
        for name in ("vehicles_mean", "ego_track_length_mean_m", "dt_s"):
            require(getattr(self, name) > 0, owner, name, "must be > 0", getattr(self, name))
        require(self.pedestrians_mean >= 0, owner, "pedestrians_mean", "must be >= 0", self.pedestrians_mean)

    @property
    def dataset(self) -> str:
        return f"synthetic-{self.name}"


FLAVOUR_SPECS: dict[str, FlavourSpec] = {
    "womd-like": FlavourSpec("womd-like", 91, 85.18, 130.45, 0.69, 11.90, 0.5, (11.0, 20.0), False),
    "nuplan-like": FlavourSpec("nuplan-like", 150, 52.18, 90.42, 0.54, 22.06, 0.45, (11.0, 15.6), True),
}

Range = tuple[float, float]
"""A uniform draw's [low, high); for integer counts, numpy's `integers(low, high)` (high excluded)."""


@dataclass(frozen=True)
class SyntheticParams:
    """Every range and probability the generator draws from; the defaults define GENERATOR_VERSION 1.

    Changing a default changes every generated set: bump GENERATOR_VERSION with it. Scale factors of the
    per-scenario targets are `min + span * quantile` (quantiles from the set's low-discrepancy sequence).
    """

    # per-scenario targets
    ego_length_factor_min: float = 0.6
    ego_length_factor_span: float = 0.8
    vehicles_factor_min: float = 0.6
    vehicles_factor_span: float = 0.8
    pedestrians_factor_min: float = 0.4
    pedestrians_factor_span: float = 1.2
    cyclists_count_range: tuple[int, int] = (0, 3)

    # layout: the main road, its intersections (nodes) and the side roads
    centreline_step_m: float = 1.0
    """Sampling step of every centreline (also the curvature profile's step)."""
    main_lanes_range: tuple[int, int] = (2, 4)
    lane_width_range_m: Range = (3.3, 3.8)
    node_radius_m: float = 3 * 3.8 + 7.0
    """Radius of an intersection's zone: room for three of the widest lanes a side on every approach."""
    ego_start_range_m: Range = (25.0, 70.0)
    """Arc length along the main road where the ego starts."""
    cross_at_ego_fraction_range: Range = (0.3, 0.7)
    """Where a crossing ego meets its first node, as a share of its path length."""
    cross_min_clearance_m: float = 5.0
    turn_max_mean_speed_mps: float = 11.0
    """An ego faster than this on average goes straight (turns are for slow egos)."""
    turn_probability: float = 0.45
    left_turn_probability: float = 0.5
    second_node_probability: float = 0.4
    second_node_gap_range_m: Range = (110.0, 160.0)
    node_gap_range_m: Range = (15.0, 40.0)
    """Clearance between a non-crossing ego's path and the nearest node (plus `node_gap_per_ego_m` per metre)."""
    node_gap_per_ego_m: float = 0.08
    node_ahead_probability: float = 0.6
    node_behind_probability: float = 0.35
    node_behind_gap_range_m: Range = (15.0, 35.0)
    node_behind_min_start_m: float = 20.0
    node_min_spacing_m: float = 100.0
    node_first_range_m: Range = (40.0, 70.0)
    ego_route_margin_factor: float = 1.1
    ego_route_margin_m: float = 25.0
    main_tail_range_m: Range = (40.0, 90.0)
    """Main road beyond the last node."""
    curve_bumps_range: tuple[int, int] = (1, 4)
    curve_bump_sigma_range_m: Range = (20.0, 60.0)
    curve_max_per_m: float = 1 / 110
    curve_taper_extra_m: float = 18.0
    curve_flat_extra_m: float = 12.0
    """Straight main road within node radius + this of a node, so approaches are straight and opposite."""
    origin_range_m: Range = (-50.0, 50.0)
    four_way_probability: float = 0.5
    side_angle_jitter_rad: float = 0.17
    side_length_range_m: Range = (60.0, 110.0)
    side_turn_extra_m: float = 40.0
    """A side road the ego turns into is at least the ego's path plus this long."""
    side_multilane_probability: float = 0.5
    side_lanes_range: tuple[int, int] = (2, 4)
    side_lanes_default: int = 2
    side_bend_max_per_m: float = 1 / 250
    side_straight_points: int = 25
    """Centreline points of a side road before its bend starts."""

    # road network
    parking_strip_m: float = 2.6
    """Kerbside strip between the outer lane and the road edge."""
    sidewalk_offset_m: float = 1.8
    """Sidewalk centre beyond the road edge."""
    layout_end_trim_m: float = 4.0
    layout_clearance_m: float = 1.0
    straight_max_deviation_rad: float = 0.8
    """A connection turning less than this is 'straight'."""
    turn_speed_factor: float = 0.6
    turn_speed_min_mps: float = 8.0
    crosswalk_probability: float = 0.6
    crosswalk_inset_m: float = 2.5
    crosswalk_half_depth_m: float = 1.5

    # occupancy: inflation of boxes in the overlap test, so "no overlap" has slack
    box_margin_length_m: float = 0.6
    box_margin_width_m: float = 0.3

    # speed profiles
    accel_mps2: float = 1.5
    decel_mps2: float = 2.5
    lateral_accel_mps2: float = 2.0
    profile_cell_m: float = 0.1
    """Arc-length cell of the speed profile's time integration (on 1 m cells speed would step)."""
    profile_min_speed_mps: float = 0.05

    # ego
    ego_route_extra_factor: float = 1.2
    ego_route_extra_m: float = 30.0
    ego_slow_start_probability: float = 0.25
    ego_slow_start_fraction_range: Range = (0.3, 0.9)
    ego_cruise_search_mps: Range = (0.5, 24.0)
    ego_cruise_search_iterations: int = 30
    ego_length_range_m: Range = (4.6, 5.1)
    ego_width_range_m: Range = (1.9, 2.1)
    ego_limit_margin_mps: float = 0.5
    ego_limit_max_mps: float = 22.0
    """Lanes of the ego's route get a limit of at least its top speed (plus the margin, up to this)."""

    # objects' validity: a cut start or end removes from this many steps up to half the scenario
    validity_cut_min_steps: int = 3
    min_valid_steps: int = 5
    """A candidate with fewer valid steps than this is dropped."""

    # vehicles (parked and moving)
    car_length_range_m: Range = (4.0, 5.3)
    car_width_range_m: Range = (1.75, 2.05)
    parked_node_clearance_m: float = 6.0
    parked_open_end_clearance_m: float = 2.0
    parked_first_jitter_m: float = 3.0
    parked_long_probability: float = 0.05
    parked_long_length_range_m: Range = (5.5, 7.5)
    parked_long_width_range_m: Range = (2.1, 2.4)
    parked_long_min_length_m: float = 5.4
    parked_gap_range_m: Range = (0.8, 5.0)
    parked_heading_sigma_rad: float = 0.03
    parked_reversed_probability: float = 0.08
    parked_cut_probability: float = 0.1
    moving_tries_per_object: int = 6
    moving_tries_extra: int = 10
    flow_speed_factor_range: Range = (0.55, 0.9)
    """Per road and direction: traffic's speed as a share of the limit."""
    cyclist_speed_range_mps: Range = (3.0, 6.0)
    cyclist_length_range_m: Range = (1.6, 1.9)
    cyclist_width_range_m: Range = (0.6, 0.8)
    stopped_probability: float = 0.08
    speed_sigma_factor: float = 0.03
    big_vehicle_probability: float = 0.05
    big_length_range_m: Range = (7.0, 11.0)
    big_width_range_m: Range = (2.3, 2.6)
    lead_in_m: float = 40.0
    """Straight run-in before a road's open end, so vehicles enter the map moving."""
    route_margin_m: float = 10.0
    start_speed_factor_range: Range = (0.8, 1.0)
    moving_cut_probability: float = 0.12

    # pedestrians
    crosswalk_walker_probability: float = 0.2
    crosswalk_overrun_m: float = 1.5
    reverse_walk_probability: float = 0.5
    standing_probability: float = 0.25
    walk_speed_range_mps: Range = (0.8, 1.6)
    sway_m: float = 0.05
    sway_rate_range: Range = (1.0, 2.0)
    pedestrian_cut_probability: float = 0.25
    pedestrian_size_range_m: Range = (0.5, 0.7)


PARAMS = SyntheticParams()
"""The parameters of GENERATOR_VERSION 1."""
