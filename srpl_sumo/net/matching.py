"""Map matching of a logged path to a connected SUMO route (hidden-Markov / Viterbi over edges).

sumolib's mapTrace matches each sample to the nearest edge by its centre line and only then asks for
connectivity, so a car on the outer lane of a multi-lane edge, a lane change between separate
parallel edges or a straight crossing over a road lane that runs through an intersection breaks the
route. Here candidates are lanes near each sample (distance to the lane itself, heading-compatible),
and a transition between candidates is only allowed along the network's edge graph; the cost of a
path weighs the samples' distances to it against the difference between driven and route distance.
A sample is skipped at a fixed cost, so a lane change onto a separate edge keeps the car on the edge
it started on (one lane off) rather than breaking the route.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..utils import checks


@dataclass(frozen=True)
class MatchSettings:
    """Weights of the matcher (kept out of NetSettings: they are fixed by the converter version)."""

    radius_m: float = 8.0
    """Lanes within this of a sample are its candidates (about two lane widths)."""
    heading_deg: float = 60.0
    """A lane whose direction differs from the vehicle's heading by more than this is no candidate."""
    sigma_m: float = 2.0
    """Emission cost of a candidate = (distance / sigma)^2."""
    beta_m: float = 5.0
    """Transition cost = |route distance - straight distance| / beta."""
    skip_cost: float = 4.0
    """Cost of leaving a sample unmatched (equals a candidate 2 sigma away)."""
    max_route_gap_m: float = 300.0
    """Transitions between samples follow the network over at most this many metres of edges."""
    prune_cost: float = 60.0
    """Hypotheses costing more than the best one plus this are dropped (keeps the matcher linear)."""

    def __post_init__(self) -> None:
        checks.positive_float(self, "radius_m", "heading_deg", "sigma_m", "beta_m", "skip_cost", "max_route_gap_m",
                              "prune_cost")


class LaneIndex:
    """All lane segments of a network in one KD-tree, and the edge graph for bounded shortest paths."""

    def __init__(self, net) -> None:  # net: sumolib.net.Net without internal edges
        a, b, lane_of, s0 = [], [], [], []
        self.lane_edge: list[str] = []
        self.edge_length: dict[str, float] = {}
        self.succ: dict[str, list[str]] = {}
        for e in net.getEdges(withInternal=False):
            eid = e.getID()
            self.edge_length[eid] = float(e.getLength())
            self.succ[eid] = [o.getID() for o in e.getOutgoing()]
            for lane in e.getLanes():
                xy = np.asarray(lane.getShape(), dtype=np.float64)[:, :2]
                if len(xy) < 2:
                    continue
                seg = np.hypot(*np.diff(xy, axis=0).T)
                scale = float(lane.getLength()) / max(float(seg.sum()), 1e-9)
                k = len(self.lane_edge)
                self.lane_edge.append(eid)
                a.append(xy[:-1])
                b.append(xy[1:])
                lane_of.append(np.full(len(seg), k))
                s0.append(scale * np.concatenate([[0.0], np.cumsum(seg)[:-1]]))
        self.a = np.concatenate(a)
        self.b = np.concatenate(b)
        self.lane_of = np.concatenate(lane_of)
        self.s0 = np.concatenate(s0)
        d = self.b - self.a
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])
        self.tree = cKDTree(0.5 * (self.a + self.b))
        self.reach_m = float(self.seg_len.max()) * 0.5 if len(self.seg_len) else 0.0
        self._paths: dict[str, dict[str, tuple[float, tuple[str, ...]]]] = {}

    def candidates(self, xy: np.ndarray, heading: float, m: MatchSettings) -> dict[str, tuple[float, float]]:
        """Edge id -> (distance to its nearest heading-compatible lane, position along the edge)."""
        idx = np.asarray(self.tree.query_ball_point(xy, m.radius_m + self.reach_m), dtype=np.int64)
        if idx.size == 0:
            return {}
        dh = np.abs((self.seg_heading[idx] - heading + np.pi) % (2 * np.pi) - np.pi)
        idx = idx[dh <= np.radians(m.heading_deg)]
        if idx.size == 0:
            return {}
        a, d, L = self.a[idx], self.b[idx] - self.a[idx], self.seg_len[idx]
        t = np.clip(((xy - a) * d).sum(axis=1) / np.maximum(L * L, 1e-12), 0.0, 1.0)
        dist = np.hypot(*(a + t[:, None] * d - xy).T)
        ok = dist <= m.radius_m
        out: dict[str, tuple[float, float]] = {}
        for i, dd, tt in zip(idx[ok].tolist(), dist[ok].tolist(), t[ok].tolist()):
            eid = self.lane_edge[self.lane_of[i]]
            if eid not in out or dd < out[eid][0]:
                out[eid] = (dd, float(self.s0[i] + tt * self.seg_len[i]))
        return out

    def on_network(self, xy: np.ndarray, heading: np.ndarray, m: MatchSettings) -> np.ndarray:
        """(N, 2) points and headings -> (N,) bool: some lane heading their way lies within `radius_m`."""
        return np.array([bool(self.candidates(p, float(h), m)) for p, h in zip(np.asarray(xy, np.float64), heading)],
                        dtype=bool)

    def paths_from(self, edge: str, max_m: float) -> dict[str, tuple[float, tuple[str, ...]]]:
        """Edges reachable from `edge`: (length of the edges strictly between, those edges)."""
        got = self._paths.get(edge)
        if got is not None:
            return got
        best: dict[str, tuple[float, tuple[str, ...]]] = {}
        heap = [(0.0, s, ()) for s in self.succ.get(edge, ())]
        heapq.heapify(heap)
        while heap:
            dist, e, via = heapq.heappop(heap)
            if e in best or e == edge:
                continue
            best[e] = (dist, via)
            nd = dist + self.edge_length[e]
            if nd <= max_m:
                for s in self.succ.get(e, ()):
                    if s not in best:
                        heapq.heappush(heap, (nd, s, via + (e,)))
        self._paths[edge] = best
        return best


def match_path(xy: np.ndarray, heading: np.ndarray, index: LaneIndex, m: MatchSettings | None = None
               ) -> tuple[str, ...]:
    """The connected edge sequence that best explains the samples `xy` (N, 2); () if none matched."""
    m = m or MatchSettings()
    # state: edge -> (cost, pos_m, xy of its last matched sample, path)
    states: dict[str, tuple[float, float, np.ndarray, tuple[str, ...]]] = {}
    unstarted = 0.0
    for p, h in zip(np.asarray(xy, dtype=np.float64), np.asarray(heading, dtype=np.float64)):
        cands = index.candidates(p, float(h), m)
        if not cands:
            continue
        new: dict[str, tuple[float, float, np.ndarray, tuple[str, ...]]] = {}
        for b, (db, pb) in cands.items():
            emit = (db / m.sigma_m) ** 2
            best = (unstarted + emit, pb, p, (b,))
            for a, (ca, pa, qa, path) in states.items():
                if ca + emit >= best[0]:
                    continue
                straight = float(np.hypot(*(p - qa)))
                if a == b:
                    route = pb - pa
                    if route < -2.0:
                        continue
                    extra = ()
                else:
                    hop = index.paths_from(a, m.max_route_gap_m).get(b)
                    if hop is None:
                        continue
                    route = index.edge_length[a] - pa + hop[0] + pb
                    extra = (*hop[1], b)
                cost = ca + emit + abs(route - straight) / m.beta_m
                if cost < best[0]:
                    best = (cost, pb, p, path + extra)
            new[b] = best
        for a, (ca, pa, qa, path) in states.items():  # skipping this sample
            skipped = ca + m.skip_cost
            if a not in new or skipped < new[a][0]:
                new[a] = (skipped, pa, qa, path)
        unstarted += m.skip_cost
        floor = min(s[0] for s in new.values())
        states = {k: v for k, v in new.items() if v[0] <= floor + m.prune_cost}
    if not states:
        return ()
    return min(states.values(), key=lambda s: s[0])[3]
