"""The drivable area covers the paved road the data shows, and still ends at kerbs."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import shapely.ops

from srpl_sumo.net.drivable import build_drivable_area
from srpl_sumo.net.settings import NetSettings
from srpl_sumo.scenario import find_scenario_files, load
from srpl_sumo.scenario.model import Lane, MapData, ObjectType, Polyline, Scenario, Track


def _still(track_id: str, x: float, y: float, steps: int = 20, kind: ObjectType = ObjectType.VEHICLE) -> Track:
    n = steps
    return Track(track_id, kind, np.full(n, x), np.full(n, y), np.zeros(n), np.zeros(n), np.zeros(n),
                 np.ones(n, bool), np.full(n, 4.5), np.full(n, 1.9))


def _two_lanes(gap_m: float, edges: tuple = (), tracks: tuple = ()) -> Scenario:
    """Two parallel 3.5 m lanes along x whose surfaces leave a `gap_m` strip between them."""
    y1 = 3.5 + gap_m
    lanes = (Lane("a", np.array([[0.0, 0.0], [100.0, 0.0]]), np.array([3.5, 3.5]), 13.0),
             Lane("b", np.array([[100.0, y1], [0.0, y1]]), np.array([3.5, 3.5]), 13.0))
    return Scenario("gap", "test", 0.1, MapData(lanes=lanes, road_edges=edges),
                    (_still("ego", 10.0, 0.0),) + tuple(tracks), "ego")


def test_gap_between_lane_groups_is_road_unless_a_kerb_runs_in_it():
    mid = np.array([[50.0, 1.75 + 1.0]])  # centre of a 2 m gap
    open_gap = build_drivable_area(_two_lanes(2.0))
    assert open_gap.contains(mid).all()
    off = build_drivable_area(_two_lanes(2.0), NetSettings(lane_gap_fill_m=0.0))
    assert not off.contains(mid).any()
    island = np.array([[0.0, 2.25], [100.0, 2.25], [100.0, 3.25], [0.0, 3.25], [0.0, 2.25]])  # a 1 m kerbed median
    kerbed = build_drivable_area(_two_lanes(2.0, edges=(Polyline("median", "ROAD_EDGE_MEDIAN", island),)))
    assert not kerbed.contains(mid).any()
    wide = build_drivable_area(_two_lanes(8.0))  # wider than lane_gap_fill_m: verge or sidewalk, not road
    assert not wide.contains(np.array([[50.0, 1.75 + 4.0]])).any()


def test_closed_kerb_around_an_island_stays_off_road_and_outline_rings_fill_by_even_odd():
    island = np.array([[40.0, 10.0], [60.0, 10.0], [60.0, 20.0], [40.0, 20.0], [40.0, 10.0]])
    d = build_drivable_area(_two_lanes(2.0, edges=(Polyline("i", "ROAD_EDGE_MEDIAN", island),)))
    assert not d.contains(np.array([[50.0, 15.0]])).any()
    outer = np.array([[-5.0, -30.0], [105.0, -30.0], [105.0, 30.0], [-5.0, 30.0], [-5.0, -30.0]])
    rings = (Polyline("o", "DRIVABLE_AREA_BOUNDARY", outer), Polyline("h", "DRIVABLE_AREA_BOUNDARY", island))
    d = build_drivable_area(_two_lanes(2.0, edges=rings))
    assert d.contains(np.array([[80.0, -20.0], [20.0, 25.0]])).all()  # inside the outline: paved
    assert not d.contains(np.array([[50.0, 15.0], [50.0, 40.0]])).any()  # its hole, and beyond it


def test_moving_logged_vehicles_are_evidence_parked_ones_and_pedestrians_are_not():
    n = 40
    x = np.linspace(30.0, 70.0, n)
    drive = Track("car", ObjectType.VEHICLE, x, np.full(n, -12.0), np.zeros(n), np.ones(n), np.zeros(n),
                  np.ones(n, bool), np.full(n, 4.5), np.full(n, 1.9))
    walk = Track("ped", ObjectType.PEDESTRIAN, x, np.full(n, -20.0), np.zeros(n), np.ones(n), np.zeros(n),
                 np.ones(n, bool), np.full(n, 0.5), np.full(n, 0.5))
    d = build_drivable_area(_two_lanes(2.0, tracks=(drive, walk, _still("parked", 50.0, -30.0, n))))
    assert d.contains(np.array([[50.0, -12.0]])).all()
    assert not d.contains(np.array([[50.0, -20.0], [50.0, -30.0]])).any()


@pytest.fixture(scope="module")
def real(shared_scenarios):
    return [load(f) for f in find_scenario_files([shared_scenarios])]


def _beyond_edges(s: Scenario, offset_m: float = 5.0) -> np.ndarray:
    """Points `offset_m` beyond each road edge (every 5 m), on the side away from the lanes, that lie
    10 m or more from every lane centreline and 5 m or more from every logged vehicle position (so
    no other road, lane or drive lies there)."""
    lanes = shapely.union_all([shapely.LineString(ln.centerline) for ln in s.map.lanes if len(ln.centerline) >= 2])
    drives = np.concatenate([t.xy[t.valid] for t in s.tracks if t.object_type is ObjectType.VEHICLE])
    drives_geom = shapely.multipoints(drives)
    out = []
    for e in s.map.road_edges:
        line = shapely.LineString(e.points) if len(e.points) >= 2 else None
        if line is None or line.length < 1.0:
            continue
        for d in np.arange(2.5, line.length, 5.0):
            a, b = line.interpolate(d), line.interpolate(min(d + 0.5, line.length))
            t = np.array([b.x - a.x, b.y - a.y])
            if np.hypot(*t) < 1e-6:
                continue
            nrm = np.array([-t[1], t[0]]) / np.hypot(*t)
            sides = [np.array([a.x, a.y]) + k * offset_m * nrm for k in (1.0, -1.0)]
            dist = [lanes.distance(shapely.Point(p)) for p in sides]
            p = sides[int(np.argmax(dist))]
            if max(dist) >= 10.0 and drives_geom.distance(shapely.Point(p)) >= 5.0:
                out.append(p)
    return np.array(out).reshape(-1, 2)


def test_points_5m_beyond_real_road_edges_are_outside(real):
    outside = total = 0
    for s in real:
        pts = _beyond_edges(s)
        if len(pts) == 0:
            continue
        inside = build_drivable_area(s).contains(pts)
        outside += int((~inside).sum())
        total += len(pts)
    assert total > 500
    assert outside / total >= 0.95


def test_nuscenes_drivable_area_outline_is_read_as_road_edges(real):
    nus = [s for s in real if s.dataset == "nuscenes"]
    assert nus
    for s in nus:
        kinds = {e.kind for e in s.map.road_edges}
        assert kinds == {"DRIVABLE_AREA_BOUNDARY"}
        assert not any(line.id.startswith("boundary_") for line in s.map.road_lines)


def test_driving_across_a_real_kerb_onto_the_pavement_is_out_of_road(real, tmp_path):
    """WOMD scenes: from the lane nearest a kerb, drive at the kerb at 8 m/s; the ego leaves the road."""
    from srpl_sumo.env.driving_env import ScenarioDrivingEnv

    s = next(sc for sc in real if sc.scenario_id == "8a346109094cd5aa")
    d = build_drivable_area(s)
    target = next(p for p in _beyond_edges(s) if not d.contains(p[None]).any())
    road = shapely.Point(target)
    lanes = shapely.union_all([shapely.LineString(ln.centerline) for ln in s.map.lanes
                               if ln.lane_type.carries_cars and len(ln.centerline) >= 2])
    start = shapely.ops.nearest_points(lanes, road)[0]
    heading = float(np.arctan2(target[1] - start.y, target[0] - start.x))
    env = ScenarioDrivingEnv(scenario_objects=[s], traffic="replay", cache_root=tmp_path)
    try:
        env.reset(seed=0)
        env.ego.set_pose(start.x, start.y, heading, 8.0)
        left = False
        for _ in range(40):
            _, _, term, _, info = env.step(np.array([0.0, 0.3]))
            if info["out_of_road"]:
                left = True
                break
        assert left and term and info["cost"] >= 1.0
        assert d.contains(np.array([[start.x, start.y]])).all()  # it started on the road
    finally:
        env.close()
