"""A junction's interior that no lane surface covers is road; its kerbed islands and corners are not."""

from __future__ import annotations

import numpy as np

from srpl_sumo.net.drivable import build_drivable_area
from srpl_sumo.net.settings import NetSettings
from srpl_sumo.scenario.model import Lane, MapData, ObjectType, Polyline, Scenario, Track

W = np.array([3.5, 3.5])


def _lane(lane_id: str, xy: list, entries: tuple = (), exits: tuple = ()) -> Lane:
    xy = np.asarray(xy, dtype=float)
    return Lane(lane_id, xy, np.full(len(xy), 3.5), 13.0, entry_lanes=entries, exit_lanes=exits)


def _junction(edges: tuple = ()) -> Scenario:
    """A 4-way junction without intersection flags (as GPUDrive JSON): approach lanes up to 15 m from the
    centre, a straight connector each way across it and a right turn in the south-east corner
    (quarter circle about (15, -15))."""
    arc = [(15 - 15 * np.cos(a), -15 + 15 * np.sin(a)) for a in np.linspace(0, np.pi / 2, 16)]
    lanes = (
        _lane("w_in", [(-60, 0), (-15, 0)], exits=("ew",)),
        _lane("ew", [(-15, 0), (15, 0)], entries=("w_in",), exits=("e_out",)),
        _lane("e_out", [(15, 0), (60, 0)], entries=("ew", "turn")),
        _lane("s_in", [(0, -60), (0, -15)], exits=("sn", "turn")),
        _lane("sn", [(0, -15), (0, 15)], entries=("s_in",), exits=("n_out",)),
        _lane("n_out", [(0, 15), (0, 60)], entries=("sn",)),
        _lane("turn", arc, entries=("s_in",), exits=("e_out",)),
    )
    n = 20
    ego = Track("ego", ObjectType.VEHICLE, np.full(n, -40.0), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
                np.ones(n, bool), np.full(n, 4.5), np.full(n, 1.9))
    return Scenario("junction", "test", 0.1, MapData(lanes=lanes, road_edges=edges), (ego,), "ego")


def test_junction_interior_between_connectors_is_road():
    pocket = np.array([[6.0, 6.0], [-6.0, 6.0]])  # between the crossing connectors, 6 m from each centreline
    assert not build_drivable_area(_junction(), NetSettings(drivable_junction_interiors=False)).contains(pocket).any()
    assert build_drivable_area(_junction()).contains(pocket).all()


def test_kerbed_island_and_kerbed_corner_inside_the_hull_stay_off_road():
    island = np.array([[-8.0, -8.0], [-4.0, -8.0], [-4.0, -4.0], [-8.0, -4.0], [-8.0, -8.0]])
    corner = np.array([(15 - 10.25 * np.cos(a), -15 + 10.25 * np.sin(a)) for a in np.linspace(0, np.pi / 2, 16)])
    edges = (Polyline("island", "ROAD_EDGE_MEDIAN", island), Polyline("corner", "ROAD_EDGE_BOUNDARY", corner))
    d = build_drivable_area(_junction(edges))
    assert d.contains(np.array([[6.0, 6.0]])).all()  # the open pocket is still road
    assert not d.contains(np.array([[-6.0, -6.0]])).any()  # the island's middle
    assert not d.contains(np.array([[8.2, -8.2]])).any()  # beyond the corner kerb, inside the lanes' hull
    assert d.contains(np.array([[5.0, -5.0]])).all()  # the junction side of that kerb
