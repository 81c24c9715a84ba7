"""Converter settings: everything that changes the produced network is here, and in the cache key."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

from ..utils import checks

CONVERTER_VERSION = "6"
"""Bumped whenever the conversion changes its output for the same scenario and settings."""


@dataclass(frozen=True)
class NetSettings:
    """How a scenario's map and tracks become a SUMO network, routes and a drivable area."""

    default_lane_width_m: float = 3.6
    """Width used where the data gives none (GPUDrive JSON) or only zeros (some WOMD lanes)."""
    min_lane_width_m: float = 2.0
    """Widths are clipped to [min, max]: SUMO lanes narrower than a car break lane changes."""
    max_lane_width_m: float = 6.5
    """Upper clip of lane widths (a few WOMD lanes report widths of a whole carriageway)."""
    speed_floor_mps: float = 13.89
    """SUMO lane speed = max(data speed limit, this): logged vehicles exceed 15 mph limits and SUMO
    refuses departures faster than the lane speed. The env sets each vehicle's speed itself."""
    link_distance_m: float = 0.5
    """Inferred connectivity (no data links): end of lane A within this of the start of lane B..."""
    link_heading_deg: float = 35.0
    """...and their headings (measured over `heading_probe_m`) within this angle."""
    heading_probe_m: float = 2.0
    """Arc length over which a lane's end/start heading is measured."""
    min_lane_length_m: float = 0.1
    """Lanes shorter than this (or with one distinct point) are contracted into a node."""
    intersection_max_length_m: float = 80.0
    """Geometric intersection inference (data without flags): a connector longer than this is road."""
    group_width_tol_m: float = 1.0
    """Parallel lanes are grouped into one multi-lane edge when their lateral distance is within this
    of the half-widths' sum along the whole of both lanes..."""
    group_lateral_tol_m: float = 0.2
    """...and varies by at most this around its mean (SUMO spreads an edge's lanes at one spacing, so
    this bounds the grouped lanes' deviation from the source centrelines)."""
    group_heading_deg: float = 15.0
    """...and their headings agree within this angle everywhere."""
    group_end_tol_m: float = 3.0
    """...and their ends lie side by side: start and end projections within this of each other."""
    drivable_margin_m: float = 0.1
    """Lane surfaces are the centreline buffered by width/2 plus this."""
    drivable_close_m: float = 0.3
    """Slivers narrower than 2x this between lane surfaces are closed (buffer out, then in)."""
    drivable_simplify_m: float = 0.1
    """Tolerance of the boundary simplification (what the side detector ray-casts against)."""
    shoulder_reach_m: float = 7.5
    """Road between a lane's border and a road edge up to this far beyond it is drivable (shoulders,
    parking strips, lanes the map leaves out); 0 turns it off."""
    drivable_include_driveways: bool = True
    """Add data-marked driveways to the drivable area (WOMD marks them; vehicles park and turn there)."""
    lane_gap_fill_m: float = 4.0
    """An uncovered gap of at most this between a lane and a parallel lane surface, with no road edge
    in it, is road (painted medians, gaps between lane groups); 0 turns it off."""
    drivable_road_edge_rings: bool = True
    """Closed road-edge rings fill by the even-odd rule: drivable-area outlines whole, other rings
    where lanes or logged drives lie inside (see `road_surface.ring_faces`)."""
    drivable_junction_interiors: bool = True
    """Fill each junction's interior (its lane surfaces' hull, cut by road edges) as road
    (`junction_area`)."""
    drivable_from_logged_vehicles: bool = True
    """Where moving logged vehicles other than the ego drove is road (car-park aisles, driveways, lanes
    missing from the map)."""
    evidence_step_stride: int = 2
    """Logged-vehicle evidence uses every n-th valid box of a track (boxes overlap from step to step)."""
    evidence_shrink_m: float = 0.2
    """Each evidence box is shrunk by this on every side (detections are drawn a little large)."""
    match_step_stride: int = 3
    """Map matching uses every n-th valid position of a track."""
    match_delta_m: float = 8.0
    """Candidate lanes for a position lie within this distance of it, measured to each lane (not to an
    edge's centre line), so outer lanes of multi-lane edges and a neighbouring separate edge qualify."""
    match_heading_deg: float = 60.0
    """A lane heading more than this away from the vehicle's heading is no candidate for that position."""
    route_fit_m: float = 4.5
    """A logged position is explained by a route when it lies within this of the route's lanes or junction
    connections (one wide lane over: a car that changed onto a separate parallel edge, or drives on a lane
    the map leaves out, stays explained)..."""
    route_min_fit: float = 0.5
    """...and a connected route is used only when it explains at least this fraction of the valid positions
    that lie on the lane network (positions in driveways or parking lots no route can explain)."""
    parked_displacement_m: float = 2.0
    """A vehicle whose valid positions span less than this is parked."""
    off_map_fraction: float = 0.5
    """A moving vehicle with fewer than this fraction of valid positions on the drivable area is off-map."""
    traffic_lights: bool = False
    """Make junctions with logged light states SUMO traffic-light junctions. Off by default: SUMO's
    default program would contradict the log unless the simulation drives the states; the junctions
    and lanes under logged lights are listed in `converted.json` either way."""
    netconvert_timeout_s: float = 120.0
    """A netconvert run taking longer than this is killed and the conversion fails."""

    def __post_init__(self) -> None:
        positive = ("default_lane_width_m", "min_lane_width_m", "max_lane_width_m", "link_distance_m",
                    "heading_probe_m", "min_lane_length_m", "intersection_max_length_m", "group_lateral_tol_m", "group_width_tol_m",
                    "group_end_tol_m", "match_delta_m", "route_fit_m", "netconvert_timeout_s")
        checks.positive_float(self, *positive)
        checks.require(self.min_lane_width_m <= self.max_lane_width_m, "NetSettings", "min_lane_width_m",
                       f"must not exceed max_lane_width_m ({self.max_lane_width_m})", self.min_lane_width_m)
        checks.require(self.min_lane_width_m <= self.default_lane_width_m <= self.max_lane_width_m, "NetSettings",
                       "default_lane_width_m", "must lie within [min_lane_width_m, max_lane_width_m]",
                       self.default_lane_width_m)
        for name in ("link_heading_deg", "group_heading_deg", "match_heading_deg"):
            checks.require(0 < getattr(self, name) < 90, "NetSettings", name, "must be in (0, 90) degrees",
                           getattr(self, name))
        checks.positive_float(self, "speed_floor_mps", "shoulder_reach_m", "lane_gap_fill_m", "evidence_shrink_m",
                              "drivable_margin_m", "drivable_close_m", "drivable_simplify_m", "parked_displacement_m",
                              allow_zero=True)
        checks.positive_int(self, "match_step_stride", "evidence_step_stride")
        checks.unit_interval(self, "route_min_fit", "off_map_fraction")

    def key(self) -> str:
        """Hash of the settings and the converter version (part of the cache key)."""
        payload = json.dumps({"version": CONVERTER_VERSION, **dataclasses.asdict(self)}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()
