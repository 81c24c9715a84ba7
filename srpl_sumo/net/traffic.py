"""Background vehicles: classified (parked / moving / off-map), moving ones map-matched to a route.

The simulation replays parked, off-map and unrouted vehicles from the log and may drive routed ones
reactively (SUMO car-following along the route). SUMO positions a vehicle by its FRONT bumper, so
departure positions are of the front bumper: centre + length/2 * (cos h, sin h).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from ..scenario.model import ObjectType, Scenario, Track
from ..utils import checks
from .drivable import DrivableArea
from .matching import LaneIndex, MatchSettings, match_path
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
    route_fit: float = 0.0
    """Of the valid positions on the lane network (a lane heading their way within `match_delta_m`), the fraction within
    `route_fit_m` of the route's lanes or junction connections; below `route_min_fit` the route is not used."""
    on_network_fraction: float = 0.0
    """Fraction of valid positions on the lane network (the rest: driveways, parking lots, unmapped road)."""

    def __post_init__(self) -> None:
        checks.one_of(self, "kind", PLAN_KINDS)

    def to_json(self) -> dict:
        return {"track_id": self.track_id, "kind": self.kind, "route_id": self.route_id,
                "route_edges": list(self.route_edges), "route_connected": self.route_connected,
                "depart_step": self.depart_step, "depart_lane_id": self.depart_lane_id,
                "depart_pos_m": self.depart_pos_m, "arrival_step": self.arrival_step,
                "valid_fraction_on_road": self.valid_fraction_on_road, "route_fit": self.route_fit,
                "on_network_fraction": self.on_network_fraction}

    @classmethod
    def from_json(cls, d: dict) -> VehiclePlan:
        return cls(str(d["track_id"]), str(d["kind"]), d["route_id"], tuple(d["route_edges"]), bool(d["route_connected"]),
                   int(d["depart_step"]), d["depart_lane_id"], float(d["depart_pos_m"]), int(d["arrival_step"]),
                   float(d["valid_fraction_on_road"]), float(d.get("route_fit", 0.0)),
                   float(d.get("on_network_fraction", 0.0)))


def front_bumper(track: Track, step: int) -> tuple[float, float]:
    h = float(track.heading[step])
    half = 0.5 * float(track.length[step])
    return float(track.x[step]) + half * np.cos(h), float(track.y[step]) + half * np.sin(h)


def route_is_connected(net, edges: tuple[str, ...]) -> bool:  # net: sumolib.net.Net
    if not edges:
        return False
    for a, b in pairwise(edges):
        if net.getEdge(b) not in net.getEdge(a).getOutgoing():
            return False
    return True


def match_track(track: Track, index: LaneIndex, settings: NetSettings) -> tuple[str, ...]:
    """Connected edges along a track's valid positions (every n-th valid sample and the last)."""
    idx = np.flatnonzero(track.valid)
    if len(idx) < 2:
        return ()
    sample = idx[:: settings.match_step_stride]
    if sample[-1] != idx[-1]:
        sample = np.append(sample, idx[-1])
    return match_path(track.xy[sample], track.heading[sample], index, _match_settings(settings))


def _match_settings(s: NetSettings) -> MatchSettings:
    return MatchSettings(radius_m=s.match_delta_m, heading_deg=s.match_heading_deg)


def connection_shapes(net_with_internal) -> dict[tuple[str, str], list[np.ndarray]]:
    """(from edge, to edge) -> shapes of the junction-internal lanes joining them."""
    out: dict[tuple[str, str], list[np.ndarray]] = {}
    for e in net_with_internal.getEdges(withInternal=False):
        for lane in e.getLanes():
            for c in lane.getOutgoing():
                via = c.getViaLaneID()
                hops = 0
                while via and hops < 8:
                    vl = net_with_internal.getLane(via)
                    out.setdefault((e.getID(), c.getTo().getID()), []).append(np.asarray(vl.getShape())[:, :2])
                    nxt = [o.getViaLaneID() for o in vl.getOutgoing() if o.getViaLaneID()]
                    via = nxt[0] if nxt else ""
                    hops += 1
    return out


def route_fit(track: Track, edges: tuple[str, ...], net, connections: dict[tuple[str, str], list[np.ndarray]],
              index: LaneIndex, settings: NetSettings) -> tuple[float, float]:
    """(fraction of the on-network valid positions within `route_fit_m` of the route, its lanes and
    junction links; fraction of valid positions on the network)."""
    import shapely

    xy = track.xy[track.valid]
    if not len(xy):
        return 0.0, 0.0
    on = index.on_network(xy, track.heading[track.valid], _match_settings(settings))
    xy = xy[on]
    if not edges or not len(xy):
        return 0.0, float(on.mean())
    lines = [np.asarray(lane.getShape())[:, :2] for e in edges for lane in net.getEdge(e).getLanes()]
    for a, b in pairwise(edges):
        lines.extend(connections.get((a, b), ()))
    geom = shapely.MultiLineString([ln for ln in lines if len(ln) >= 2])
    return float((shapely.distance(shapely.points(xy), geom) <= settings.route_fit_m).mean()), float(on.mean())


def _depart(track: Track, step: int, net, first_edge: str) -> tuple[str | None, float]:
    fx, fy = front_bumper(track, step)
    best: tuple[float, str, float] | None = None
    for lane in net.getEdge(first_edge).getLanes():
        pos, dist = lane.getClosestLanePosAndDist((fx, fy))
        if best is None or dist < best[0]:
            best = (dist, lane.getID(), float(np.clip(pos, 0.0, lane.getLength())))
    return (best[1], best[2]) if best else (None, 0.0)


def plan_vehicle(track: Track, net, index: LaneIndex, connections: dict[tuple[str, str], list[np.ndarray]],
                 drivable: DrivableArea, settings: NetSettings, route_id: str) -> VehiclePlan:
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
    edges = match_track(track, index, settings)
    connected = route_is_connected(net, edges)
    fit, on_network = route_fit(track, edges if connected else (), net, connections, index, settings)
    lane_id, pos = (None, 0.0)
    used = connected and fit >= settings.route_min_fit
    if used:
        lane_id, pos = _depart(track, first, net, edges[0])
    return VehiclePlan(track.id, "moving", route_id if used else None, edges, connected, first,
                       lane_id, pos, last, on_road, fit, on_network)


def _fit_all(xy: np.ndarray, edges: tuple[str, ...], net, connections: dict[tuple[str, str], list[np.ndarray]],
             fit_m: float) -> float:
    """Fraction of `xy` within `fit_m` of the route's lanes and its junction links (positions inside a
    junction included, which `route_fit` leaves to the lanes heading their way)."""
    import shapely

    lines = [np.asarray(lane.getShape())[:, :2] for e in edges for lane in net.getEdge(e).getLanes()]
    for a, b in pairwise(edges):
        lines.extend(connections.get((a, b), ()))
    lines = [ln for ln in lines if len(ln) >= 2]
    if not lines or not len(xy):
        return 0.0
    return float((shapely.distance(shapely.points(xy), shapely.MultiLineString(lines)) <= fit_m).mean())


def junction_route(track: Track, edges: tuple[str, ...], net, connections: dict[tuple[str, str], list[np.ndarray]],
                   settings: NetSettings) -> tuple[tuple[str, ...], float] | None:
    """A route for a drive that starts or ends inside a junction (or never leaves one), which the lane
    matcher cannot explain: the matched edges with the junction link before the first and / or after the
    last that the drive follows, or for no matched edge the one link it follows. The best by the share of
    all valid positions within `route_fit_m` (`_fit_all`), when that share reaches `route_min_fit`."""
    import shapely

    xy = track.xy[track.valid & np.isfinite(track.x) & np.isfinite(track.y)]
    if len(xy) < 2:
        return None
    ends = shapely.points(xy[[0, -1]])

    def near_end(key: tuple[str, str]) -> bool:
        lines = [ln for ln in connections.get(key, ()) if len(ln) >= 2]
        return bool(lines) and float(shapely.distance(ends, shapely.MultiLineString(lines)).min()) <= settings.route_fit_m

    if edges:
        before = [()] + [(a,) for (a, b) in connections if b == edges[0] and near_end((a, b))]
        after = [()] + [(b,) for (a, b) in connections if a == edges[-1] and near_end((a, b))]
        candidates = [pre + edges + post for pre in before for post in after if pre or post]
    else:
        candidates = [key for key in connections if near_end(key)]
    best: tuple[tuple[str, ...], float] | None = None
    for route in candidates:
        if len(set(route)) != len(route):  # a loop back onto the route is no explanation
            continue
        fit = _fit_all(xy, route, net, connections, settings.route_fit_m)
        if fit >= settings.route_min_fit and (best is None or fit > best[1]):
            best = (route, fit)
    return best


def beside_route(track: Track, plan: VehiclePlan, net, connections: dict[tuple[str, str], list[np.ndarray]],
                 settings: NetSettings) -> tuple[tuple[str, ...], float] | None:
    """The matched route of a drive that runs one lane beside it (a lane the map leaves out, e.g. a kerb-side
    lane next to the only mapped one): its share of valid positions within `route_fit_m` plus one
    `default_lane_width_m`, when that reaches `route_min_fit` and the drive stays on the drivable area."""
    if not plan.route_connected or not plan.route_edges or plan.valid_fraction_on_road < settings.off_map_fraction:
        return None
    xy = track.xy[track.valid & np.isfinite(track.x) & np.isfinite(track.y)]
    fit = _fit_all(xy, plan.route_edges, net, connections, settings.route_fit_m + settings.default_lane_width_m)
    return (plan.route_edges, fit) if fit >= settings.route_min_fit else None


def _ego_through_junction(t: Track, plan: VehiclePlan, net, connections: dict[tuple[str, str], list[np.ndarray]],
                          s: NetSettings) -> VehiclePlan:
    """The ego's plan with a junction route (`junction_route`), else the matched route one lane over
    (`beside_route`), when the matched route is not used."""
    if plan.route_id or plan.kind == "off_map":
        return plan
    found = junction_route(t, plan.route_edges if plan.route_connected else (), net, connections, s)
    if found is None:
        found = beside_route(t, plan, net, connections, s)
    if found is None:
        return plan
    edges, fit = found
    lane, pos = _depart(t, plan.depart_step, net, edges[0])
    return VehiclePlan(t.id, plan.kind, "ego_route", edges, True, plan.depart_step, lane, pos, plan.arrival_step,
                       plan.valid_fraction_on_road, fit, plan.on_network_fraction)


def plan_traffic(scenario: Scenario, net, drivable: DrivableArea, settings: NetSettings | None = None,
                 connections: dict[tuple[str, str], list[np.ndarray]] | None = None
                 ) -> tuple[tuple[VehiclePlan, ...], VehiclePlan | None]:
    """One plan per vehicle track other than the ego, and the ego's own plan (its reference route).
    `connections` (see `connection_shapes`) lets the route fit count positions inside junctions."""
    s = settings or NetSettings()
    connections = connections or {}
    plans = []
    ego_plan = None
    index = LaneIndex(net)
    for i, t in enumerate(scenario.tracks):
        if t.object_type is not ObjectType.VEHICLE:
            continue
        if t.id == scenario.ego_id:
            ego_plan = plan_vehicle(t, net, index, connections, drivable, s, "ego_route")
            if ego_plan.kind != "moving":  # a standing ego still gets the route it stands on
                edges = match_track(t, index, s)
                connected = route_is_connected(net, edges)
                fit, on_network = route_fit(t, edges if connected else (), net, connections, index, s)
                ok = connected and fit >= s.route_min_fit
                lane, pos = _depart(t, ego_plan.depart_step, net, edges[0]) if ok else (None, 0.0)
                ego_plan = VehiclePlan(t.id, ego_plan.kind, "ego_route" if ok else None, edges, connected,
                                       ego_plan.depart_step, lane, pos, ego_plan.arrival_step,
                                       ego_plan.valid_fraction_on_road, fit, on_network)
            ego_plan = _ego_through_junction(t, ego_plan, net, connections, s)
            continue
        plans.append(plan_vehicle(t, net, index, connections, drivable, s, f"r{i}"))
    return tuple(plans), ego_plan
