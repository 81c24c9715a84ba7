"""Scenario -> converted SUMO scenario (network, routes, drivable area, plans), cached on disk.

A conversion lives in `cache_root/<dataset>/<scenario_id>-<hash12>/`, where the hash covers the
scenario's content, the settings and the converter version. It is built in a temporary folder and
renamed into place, so a reader never sees half a conversion and a killed batch leaves none.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ..scenario.errors import ScenarioError
from ..scenario.model import Scenario
from ..utils.io import atomic_write_json
from ..utils.provenance import versions
from .drivable import DrivableArea, build_drivable_area
from .lane_graph import LaneGraph, build_lane_graph
from .netconvert import NetconvertError, run_netconvert
from .network import NetworkPlan, plan_network
from .plainxml import restore_lane_shapes, write_plain_xml
from .routes import write_route_file
from .settings import CONVERTER_VERSION, NetSettings
from .tls import traffic_light_nodes
from .traffic import VehiclePlan, connection_shapes, plan_traffic

NET_NAME = "network.net.xml"
ROUTE_NAME = "routes.rou.xml"
DRIVABLE_NAME = "drivable.npz"
INDEX_NAME = "converted.json"
"""Written last: its presence marks a complete conversion."""


@dataclass(frozen=True, eq=False)
class ConvertedScenario:
    """Everything the simulation needs from a converted scenario, read from its cache folder."""

    directory: Path
    net_file: Path
    route_file: Path
    drivable: DrivableArea
    plans: tuple[VehiclePlan, ...]
    """One per vehicle track other than the ego."""
    ego_plan: VehiclePlan | None
    ego_route_id: str | None
    """Route id of the ego's logged path in the route file (the reference route); None if unroutable."""
    ego_route_edges: tuple[str, ...]
    report: dict
    scenario_hash: str
    lane_map: dict
    """Source lane id -> {"lane": sumo lane id} or {"via": [sumo internal lane ids]}; absent if not carried."""

    def plan(self, track_id: str) -> VehiclePlan:
        for p in self.plans:
            if p.track_id == track_id:
                return p
        raise KeyError(track_id)


class ConversionError(RuntimeError):
    """A scenario that could not be converted; the message names the scenario and the reason."""


def cache_directory(scenario: Scenario, cache_root: Path | str, settings: NetSettings) -> Path:
    import hashlib

    key = hashlib.sha256(f"{scenario.content_hash()}|{settings.key()}".encode()).hexdigest()[:12]
    safe_id = re.sub(r"[^A-Za-z0-9_.@-]+", "_", scenario.scenario_id)[:80] or "scenario"
    safe_ds = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario.dataset) or "unknown"
    return Path(cache_root) / safe_ds / f"{safe_id}-{key}"


def convert(scenario: Scenario, cache_root: Path | str = "sumo_nets", settings: NetSettings | None = None
            ) -> ConvertedScenario:
    """The converted scenario, from the cache when present, else built (netconvert) and cached."""
    s = settings or NetSettings()
    target = cache_directory(scenario, cache_root, s)
    if (target / INDEX_NAME).is_file():
        try:
            return load_converted(target)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is rebuilt
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        _build(scenario, s, tmp)
        if target.exists():
            shutil.rmtree(target, ignore_errors=True)
        try:
            os.replace(tmp, target)
        except OSError:  # another process put it there first: theirs is as good as ours
            if not (target / INDEX_NAME).is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return load_converted(target)


def load_converted(directory: Path | str) -> ConvertedScenario:
    """Read a conversion from its folder (a few ms: two JSON-free files and one small npz)."""
    d = Path(directory)
    with open(d / INDEX_NAME, encoding="utf-8") as f:
        index = json.load(f)
    plans = tuple(VehiclePlan.from_json(p) for p in index["plans"])
    ego = VehiclePlan.from_json(index["ego_plan"]) if index.get("ego_plan") else None
    return ConvertedScenario(
        directory=d, net_file=d / NET_NAME, route_file=d / ROUTE_NAME,
        drivable=DrivableArea.load(d / DRIVABLE_NAME), plans=plans, ego_plan=ego,
        ego_route_id=index["ego_route_id"], ego_route_edges=tuple(index["ego_route_edges"]),
        report=index["report"], scenario_hash=index["scenario_hash"], lane_map=index["lane_map"])


def _build(scenario: Scenario, s: NetSettings, out: Path) -> None:
    import sumolib

    name = scenario.source_path or scenario.scenario_id
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    car_lanes = [ln for ln in scenario.map.lanes if ln.lane_type.carries_cars]
    if not car_lanes:
        raise ScenarioError(name, "map.lanes", "no car lanes: nothing to build a network from")
    graph = build_lane_graph(scenario, s)
    plan = plan_network(graph, s)
    if not plan.edges:
        raise ScenarioError(name, "map.lanes", "no lane survived cleaning: the network would be empty")
    lights = traffic_light_nodes(scenario, graph, plan)
    tls = lights if s.traffic_lights else {}
    seconds["lane_graph"] = time.perf_counter() - t0

    t = time.perf_counter()
    plain = write_plain_xml(plan, out, tls_nodes=frozenset(tls))
    try:
        messages = run_netconvert(plain, out / NET_NAME, name, s.netconvert_timeout_s)
    except NetconvertError as e:
        raise ConversionError(str(e)) from None
    messages["lanes_restored"] = restore_lane_shapes(out / NET_NAME, plan)
    seconds["netconvert"] = time.perf_counter() - t

    t = time.perf_counter()
    drivable = build_drivable_area(scenario, s, graph)
    drivable.save(out / DRIVABLE_NAME)
    seconds["drivable"] = time.perf_counter() - t

    t = time.perf_counter()
    net = sumolib.net.readNet(str(out / NET_NAME), withInternal=True)
    lane_map, geometry = geometry_check(graph, plan, net)
    connections = connection_shapes(net)
    seconds["geometry_check"] = time.perf_counter() - t

    t = time.perf_counter()
    net = sumolib.net.readNet(str(out / NET_NAME), withInternal=False)  # routes hold normal edges only
    plans, ego_plan = plan_traffic(scenario, net, drivable, s, connections)
    write_route_file(out / ROUTE_NAME, plans, ego_plan)
    seconds["traffic"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t0

    ego_xy = scenario.ego.xy[scenario.ego.valid] if scenario.ego_id else np.zeros((0, 2))
    report = _report(scenario, graph, plan, net, messages, plans, ego_plan, geometry, tls, lights, seconds,
                     float(drivable.contains(ego_xy).mean()) if len(ego_xy) else 0.0, drivable)
    atomic_write_json(out / "settings.json", {"converter_version": CONVERTER_VERSION, "settings": s,
                                              "versions": versions()})
    atomic_write_json(out / "geometry.json", geometry)
    atomic_write_json(out / INDEX_NAME, {
        "scenario_id": scenario.scenario_id, "dataset": scenario.dataset, "source_path": scenario.source_path,
        "scenario_hash": scenario.content_hash(), "settings_key": s.key(),
        "plans": [p.to_json() for p in plans], "ego_plan": ego_plan.to_json() if ego_plan else None,
        "ego_route_id": ego_plan.route_id if ego_plan else None,
        "ego_route_edges": list(ego_plan.route_edges) if ego_plan and ego_plan.route_id else [],
        "report": report, "lane_map": lane_map, "traffic_lights": lights,
    })


def _internal_chain(net, via: str) -> list[str]:
    chain = [via]
    while len(chain) < 8:
        nxt = [c.getViaLaneID() for c in net.getLane(chain[-1]).getOutgoing() if c.getViaLaneID()]
        if not nxt:
            break
        chain.append(nxt[0])
    return chain


def geometry_check(graph: LaneGraph, plan: NetworkPlan, net) -> tuple[dict, dict]:
    """Per source lane: which SUMO lane (or junction connection) carries it, its Hausdorff distance to
    the source centreline and its length ratio. Returns (lane_map, geometry)."""
    lane_map: dict[str, dict] = {}
    geometry: dict[str, dict] = {}
    for k, (eid, i) in plan.lane_index.items():
        sumo_lane = net.getLane(f"{eid}_{i}")
        src = plan.lanes[k].xy
        shape = np.asarray(sumo_lane.getShape())
        dev = shapely.hausdorff_distance(shapely.LineString(src), shapely.LineString(shape))
        lane_map[k] = {"lane": sumo_lane.getID()}
        geometry[k] = {"carrier": sumo_lane.getID(), "deviation_m": float(dev),
                       "length_ratio": float(sumo_lane.getLength() / max(plan.lanes[k].length_m, 1e-9))}
    conns: dict[tuple[str, int, str, int], list[str]] = {}
    for e in net.getEdges(withInternal=False):
        for lane in e.getLanes():
            for c in lane.getOutgoing():
                if c.getViaLaneID():
                    key = (c.getFrom().getID(), c.getFromLane().getIndex(), c.getTo().getID(), c.getToLane().getIndex())
                    conns[key] = _internal_chain(net, c.getViaLaneID())
    for c in plan.connections:
        if not c.via:
            continue
        chain = conns.get((c.from_edge, c.from_lane, c.to_edge, c.to_lane))
        if not chain:
            continue
        shape = np.concatenate([np.asarray(net.getLane(v).getShape()) for v in chain])
        length = sum(net.getLane(v).getLength() for v in chain)
        src = c.shape
        src_len = float(np.hypot(*np.diff(src, axis=0).T).sum())
        dev = float(shapely.hausdorff_distance(shapely.LineString(src), shapely.LineString(shape)))
        ratio = length / max(src_len, 1e-9)
        for v in c.via:
            old = geometry.get(v)
            if old is None or dev < old["deviation_m"]:
                lane_map[v] = {"via": chain}
                geometry[v] = {"carrier": "|".join(chain), "deviation_m": dev, "length_ratio": float(ratio)}
    for src_id, k in graph.aliases.items():
        if src_id != k and k and k in geometry:
            lane_map[src_id] = lane_map[k]
            geometry[src_id] = dict(geometry[k], duplicate_of=k)
        elif not k:
            geometry[src_id] = {"carrier": "node", "deviation_m": 0.0, "length_ratio": 1.0, "contracted": True}
    return lane_map, geometry


def geometry_summary(geometry: dict, source_lane_ids: list[str], max_dev_m: float = 0.25, max_len_err: float = 0.02
                     ) -> dict:
    """Fraction of source car lanes carried within `max_dev_m` and with length within `max_len_err`."""
    ok = carried = 0
    devs = []
    for k in source_lane_ids:
        g = geometry.get(k)
        if g is None:
            continue
        carried += 1
        devs.append(g["deviation_m"])
        if g["deviation_m"] <= max_dev_m and abs(g["length_ratio"] - 1.0) <= max_len_err:
            ok += 1
    n = max(len(source_lane_ids), 1)
    return {"car_lanes": len(source_lane_ids), "carried": carried, "within_tolerance": ok,
            "fraction_within_tolerance": ok / n,
            "deviation_m_p50": float(np.median(devs)) if devs else 0.0,
            "deviation_m_max": float(np.max(devs)) if devs else 0.0}


def _report(scenario: Scenario, graph: LaneGraph, plan: NetworkPlan, net, messages: dict,
            plans: tuple[VehiclePlan, ...], ego_plan: VehiclePlan | None, geometry: dict, tls: dict, lights: dict,
            seconds: dict, ego_inside: float, drivable: DrivableArea) -> dict:
    edges = net.getEdges(withInternal=False)
    n_conn = sum(len(lane.getOutgoing()) for e in edges for lane in e.getLanes())
    junctions = [n for n in net.getNodes() if n.getType() not in ("dead_end", "internal")]
    kinds = {k: sum(p.kind == k for p in plans) for k in ("parked", "moving", "off_map")}
    car_ids = [ln.id for ln in scenario.map.lanes if ln.lane_type.carries_cars]
    return {
        "scenario_id": scenario.scenario_id, "dataset": scenario.dataset,
        "lanes": len(scenario.map.lanes), "car_lanes": len(car_ids),
        "edges": len(edges), "sumo_lanes": sum(e.getLaneNumber() for e in edges),
        "multi_lane_edges": sum(e.getLaneNumber() > 1 for e in edges),
        "junctions": len(junctions), "intersection_junctions": plan.stats["junction_nodes"],
        "traffic_light_junctions": len(tls), "logged_light_junctions": len(lights),
        "connections": n_conn, "plan_connections": len(plan.connections),
        "lane_graph": graph.stats, "network": plan.stats,
        "lanes_not_grouped": plan.stats["neighbour_pairs_not_grouped"],
        "geometry": geometry_summary(geometry, car_ids),
        "drivable": {"area_m2": float(drivable.polygon.area), "boundary_segments": len(drivable.boundary_segments),
                     "ego_inside_fraction": ego_inside},
        "vehicles": len(plans), **{f"vehicles_{k}": v for k, v in kinds.items()},
        "vehicles_routed": sum(p.route_id is not None for p in plans),
        "vehicles_moving_routed": sum(p.route_id is not None for p in plans if p.kind == "moving"),
        "vehicles_connected_low_fit": sum(p.route_connected and p.route_id is None for p in plans),
        "route_fit_median": float(np.median([p.route_fit for p in plans if p.route_id])) if any(
            p.route_id for p in plans) else 0.0,
        "ego_route_fit": ego_plan.route_fit if ego_plan else 0.0,
        "ego_routed": bool(ego_plan and ego_plan.route_id),
        "netconvert": messages, "seconds": {k: round(v, 4) for k, v in seconds.items()},
    }
