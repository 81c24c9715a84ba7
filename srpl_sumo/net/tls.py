"""Logged traffic lights -> the junctions they control (WOMD `dynamic_map_states`: one state per lane)."""

from __future__ import annotations

from ..scenario.model import Scenario
from .lane_graph import LaneGraph
from .network import NetworkPlan

_LANE_KEYS = ("lane", "lane_id", "lane_ids", "controlled_lane", "controlled_lanes")


def _lanes_of(light: object) -> list[str]:
    if not hasattr(light, "get"):
        return []
    for key in _LANE_KEYS:
        v = light.get(key)  # type: ignore[union-attr]
        if v is None:
            continue
        if isinstance(v, (list, tuple)):
            return [str(x) for x in v]
        return [str(v)]
    return []


def traffic_light_nodes(scenario: Scenario, graph: LaneGraph, plan: NetworkPlan) -> dict[str, list[str]]:
    """Node id -> source lane ids whose logged light stands at that node."""
    node_of: dict[str, str] = {}
    for c in plan.connections:
        for v in c.via:
            node_of.setdefault(v, plan.edges[c.from_edge].to_node)
    for k, (eid, _) in plan.lane_index.items():
        node_of.setdefault(k, plan.edges[eid].to_node)
    out: dict[str, list[str]] = {}
    for light in scenario.traffic_lights:
        for lane in _lanes_of(light):
            k = graph.aliases.get(lane, "")
            node = node_of.get(k)
            if node is not None and plan.nodes[node].is_junction:
                out.setdefault(node, []).append(lane)
    return out
