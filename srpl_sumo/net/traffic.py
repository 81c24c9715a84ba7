"""Background vehicles: classified (parked / moving / off-map), moving ones map-matched to a route.

The simulation replays parked, off-map and unrouted vehicles from the log and may drive routed ones
reactively (SUMO car-following along the route). SUMO positions a vehicle by its FRONT bumper, so
departure positions are of the front bumper: centre + length/2 * (cos h, sin h).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenario.model import ObjectType, Scenario, Track
from .drivable import DrivableArea
from .settings import NetSettings

PLAN_KINDS = ("parked", "moving", "off_map")


@dataclass(frozen=True)
class VehiclePlan:
    """How the simulation brings one logged vehicle into SUMO."""

    track_id: str
    kind: str
    """"parked" (valid positions span < 2 m), "moving", or "off_map" (mostly off the drivable area)."""
    route_id: str | None
    """Id of the `<route>` in the route file; None when unrouted (replayed from the log)."""
    route_edges: tuple[str, ...]
    """Matched edges (kept even when not connected, for diagnosis)."""
    route_connected: bool
    """True when each edge of `route_edges` leads to the next in the network."""
    depart_step: int
    """First valid step: the vehicle enters here."""
    depart_lane_id: str | None
    """SUMO lane id (`edge_index`) holding the front bumper at `depart_step`, on the route's first edge."""
    depart_pos_m: float
    """Front-bumper position along `depart_lane_id` at `depart_step` (0 when unrouted)."""
    arrival_step: int
    """Last valid step."""
    valid_fraction_on_road: float
    """Fraction of valid positions inside the drivable area."""

    def __post_init__(self) -> None:
        if self.kind not in PLAN_KINDS:
            raise ValueError(f"VehiclePlan.kind must be one of {PLAN_KINDS}, got {self.kind!r}")

    def to_json(self) -> dict:
        return {"track_id": self.track_id, "kind": self.kind, "route_id": self.route_id,
                "route_edges": list(self.route_edges), "route_connected": self.route_connected,
                "depart_step": self.depart_step, "depart_lane_id": self.depart_lane_id,
                "depart_pos_m": self.depart_pos_m, "arrival_step": self.arrival_step,
                "valid_fraction_on_road": self.valid_fraction_on_road}

    @classmethod
    def from_json(cls, d: dict) -> VehiclePlan:
        return cls(str(d["track_id"]), str(d["kind"]), d["route_id"], tuple(d["route_edges"]), bool(d["route_connected"]),
                   int(d["depart_step"]), d["depart_lane_id"], float(d["depart_pos_m"]), int(d["arrival_step"]),
                   float(d["valid_fraction_on_road"]))


def front_bumper(track: Track, step: int) -> tuple[float, float]:
    h = float(track.heading[step])
    half = 0.5 * float(track.length[step])
    return float(track.x[step]) + half * np.cos(h), float(track.y[step]) + half * np.sin(h)


def route_is_connected(net, edges: tuple[str, ...]) -> bool:  # net: sumolib.net.Net
    if not edges:
        return False
    for a, b in zip(edges[:-1], edges[1:]):
        if net.getEdge(b) not in net.getEdge(a).getOutgoing():
            return False
    return True


def match_track(track: Track, net, settings: NetSettings) -> tuple[str, ...]:
    """Edges along a track's valid positions (sumolib mapTrace on every n-th valid sample)."""
    import sumolib

    idx = np.flatnonzero(track.valid)
    if len(idx) < 2:
        return ()
    sample = idx[:: settings.match_step_stride]
    if sample[-1] != idx[-1]:
        sample = np.append(sample, idx[-1])
    trace = [(float(track.x[i]), float(track.y[i])) for i in sample]
    try:
        edges = sumolib.route.mapTrace(trace, net, settings.match_delta_m, fillGaps=100.0, direction=True)
    except Exception:  # sumolib raises on degenerate traces; an unmatched vehicle is replayed
        return ()
    out: list[str] = []
    for e in edges:
        eid = e.getID()
        if not out or out[-1] != eid:
            out.append(eid)
    return tuple(out)


def repair_gaps(net, edges: tuple[str, ...], max_gap_m: float = 150.0) -> tuple[str, ...]:
    """Splice the shortest network path into each break of a matched edge sequence (mapTrace skips
    short edges between far-apart samples); a break with no path of at most `max_gap_m` stays."""
    if len(edges) < 2:
        return edges
    out = [edges[0]]
    for b in edges[1:]:
        a = out[-1]
        ea, eb = net.getEdge(a), net.getEdge(b)
        if eb in ea.getOutgoing():
            out.append(b)
            continue
        path, _ = net.getShortestPath(ea, eb, maxCost=max_gap_m + ea.getLength() + eb.getLength())
        if path:
            out.extend(e.getID() for e in path[1:])
        else:
            out.append(b)
    return tuple(out)


def _depart(track: Track, step: int, net, first_edge: str) -> tuple[str | None, float]:
    fx, fy = front_bumper(track, step)
    best: tuple[float, str, float] | None = None
    for lane in net.getEdge(first_edge).getLanes():
        pos, dist = lane.getClosestLanePosAndDist((fx, fy))
        if best is None or dist < best[0]:
            best = (dist, lane.getID(), float(np.clip(pos, 0.0, lane.getLength())))
    return (best[1], best[2]) if best else (None, 0.0)


def plan_vehicle(track: Track, net, drivable: DrivableArea, settings: NetSettings, route_id: str) -> VehiclePlan:
    idx = np.flatnonzero(track.valid)
    if len(idx) == 0:
        return VehiclePlan(track.id, "off_map", None, (), False, 0, None, 0.0, -1, 0.0)
    first, last = int(idx[0]), int(idx[-1])
    xy = track.xy[idx]
    on_road = float(drivable.contains(xy).mean())
    span = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
    if span < settings.parked_displacement_m:
        return VehiclePlan(track.id, "parked", None, (), False, first, None, 0.0, last, on_road)
    if on_road < settings.off_map_fraction:
        return VehiclePlan(track.id, "off_map", None, (), False, first, None, 0.0, last, on_road)
    edges = repair_gaps(net, match_track(track, net, settings))
    connected = route_is_connected(net, edges)
    lane_id, pos = (None, 0.0)
    if connected:
        lane_id, pos = _depart(track, first, net, edges[0])
    return VehiclePlan(track.id, "moving", route_id if connected else None, edges, connected, first,
                       lane_id, pos, last, on_road)


def plan_traffic(scenario: Scenario, net, drivable: DrivableArea, settings: NetSettings | None = None
                 ) -> tuple[tuple[VehiclePlan, ...], VehiclePlan | None]:
    """One plan per vehicle track other than the ego, and the ego's own plan (its reference route)."""
    s = settings or NetSettings()
    plans = []
    ego_plan = None
    for i, t in enumerate(scenario.tracks):
        if t.object_type is not ObjectType.VEHICLE:
            continue
        if t.id == scenario.ego_id:
            ego_plan = plan_vehicle(t, net, drivable, s, "ego_route")
            if ego_plan.kind != "moving":  # a standing ego still gets the route it stands on
                edges = repair_gaps(net, match_track(t, net, s))
                ok = route_is_connected(net, edges)
                lane, pos = _depart(t, ego_plan.depart_step, net, edges[0]) if ok else (None, 0.0)
                ego_plan = VehiclePlan(t.id, ego_plan.kind, "ego_route" if ok else None, edges, ok,
                                       ego_plan.depart_step, lane, pos, ego_plan.arrival_step,
                                       ego_plan.valid_fraction_on_road)
            continue
        plans.append(plan_vehicle(t, net, drivable, s, f"r{i}"))
    return tuple(plans), ego_plan
