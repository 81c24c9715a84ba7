"""An ego whose logged drive starts inside a junction is routed through the junction link
it follows (reduced from the real WOMD ego of 1e1217cdaa30b56a, which waits 5 s mid-turn and was unroutable);
one that drives a lane the map leaves out beside its only lane is routed on that lane's edge."""

from __future__ import annotations

import numpy as np

from srpl_sumo.net import convert
from srpl_sumo.net.settings import NetSettings
from srpl_sumo.scenario.model import Lane, MapData, ObjectType, Polyline, Scenario, Track


def _line(p0, p1, n=20):
    return np.linspace(p0, p1, n)


def _turn(n=20):
    """The right turn's centreline from the west road's end (-8, 0) to the north road's start (0, 8)."""
    a = np.linspace(-np.pi / 2, 0.0, n)
    return np.stack([-8.0 + 8.0 * np.sin(a + np.pi / 2), 8.0 + 8.0 * np.sin(a)], axis=1) * [1, 1]


def _junction(ego_xy: np.ndarray, ego_heading: np.ndarray) -> Scenario:
    w = np.full(20, 3.6)
    lanes = (
        Lane("W", _line((-120, 0), (-8, 0)), w, 13.9, exit_lanes=("IWE", "IWN")),
        Lane("IWE", _line((-8, 0), (8, 0)), w, 13.9, entry_lanes=("W",), exit_lanes=("E",), is_intersection=True),
        Lane("IWN", _turn(), w, 13.9, entry_lanes=("W",), exit_lanes=("N",), is_intersection=True),
        Lane("E", _line((8, 0), (120, 0)), w, 13.9, entry_lanes=("IWE",)),
        Lane("N", _line((0, 8), (0, 120)), w, 13.9, entry_lanes=("IWN",)),
    )
    t = len(ego_xy)
    ego = Track("ego", ObjectType.VEHICLE, ego_xy[:, 0], ego_xy[:, 1], ego_heading, np.full(t, 3.0), np.zeros(t),
                np.ones(t, bool), np.full(t, 4.5), np.full(t, 1.9))
    return Scenario("junction-start", "synthetic-test", 0.1, MapData(lanes=lanes), (ego,), "ego")


def _drive_from_inside_the_junction() -> tuple[np.ndarray, np.ndarray]:
    turn = _turn(40)
    heading = np.arctan2(*np.gradient(turn, axis=0).T[::-1])
    wait = np.repeat(turn[20:21], 55, axis=0)  # waits mid-turn for 5.5 s, as the logged drivers did
    rest = turn[20:]
    up = _line((0, 8.5), (0, 22), 16)
    xy = np.concatenate([wait, rest, up])
    h = np.concatenate([np.full(55, heading[20]), heading[20:], np.full(16, np.pi / 2)])
    return xy, h


def test_drive_starting_inside_a_junction_is_routed_through_its_link(tmp_path):
    xy, h = _drive_from_inside_the_junction()
    c = convert(_junction(xy, h), tmp_path)
    assert c.ego_route_edges, f"unroutable: matched {c.ego_plan.route_edges}, fit {c.ego_plan.route_fit:.2f}"
    assert len(c.ego_route_edges) == 2  # the west road, then (through the turn) the north road
    assert c.ego_plan.route_fit >= 0.5



def test_drive_one_lane_beside_the_only_mapped_lane_is_routed_on_it(tmp_path):
    """Reduced from track 32 of tfrecord-00003-of-01000_109 (unroutable as an ego): a 150 m drive 4.4-4.6 m
    beside the road's one mapped lane (here 4.7-4.9 m: beyond the plain 4.5 m fit), between it and the kerb
    (a kerb-side lane the map leaves out)."""
    lanes = (Lane("A", _line((0, 0), (200, 0)), np.full(20, 3.5), 13.9),)
    kerbs = (Polyline("k0", "ROAD_EDGE_BOUNDARY", _line((0, -8.6), (200, -8.6))),
             Polyline("k1", "ROAD_EDGE_BOUNDARY", _line((0, 2.5), (200, 2.5))))
    t = 91
    xy = np.stack([np.linspace(20, 170, t), np.linspace(-4.7, -4.9, t)], axis=1)
    ego = Track("ego", ObjectType.VEHICLE, xy[:, 0], xy[:, 1], np.zeros(t), np.full(t, 16.0), np.zeros(t),
                np.ones(t, bool), np.full(t, 4.5), np.full(t, 1.9))
    s = Scenario("beside", "synthetic-test", 0.1, MapData(lanes=lanes, road_edges=kerbs), (ego,), "ego")
    c = convert(s, tmp_path)
    assert c.ego_route_edges, f"unroutable: matched {c.ego_plan.route_edges}, fit {c.ego_plan.route_fit:.2f}"
    assert c.ego_plan.route_fit >= 0.5
    assert np.abs(xy[:, 1]).min() > NetSettings().route_fit_m  # no position within the plain fit of lane A
