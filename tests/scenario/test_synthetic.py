"""The synthetic generator: deterministic, study-like statistics, drivable and overlap-free tracks."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from srpl_sumo.scenario import ObjectType, Scenario, validate_scenario
from srpl_sumo.scenario.stats import stats_table, study_targets
from srpl_sumo.scenario.synthetic import FLAVOURS, generate_scenario, generate_set

STATS_COUNT = 40  # enough for the intersection ratio to settle (low-discrepancy targets), ~3 s per flavour
CHECK_COUNT = 8  # scenarios per flavour for the per-step geometric checks


@pytest.fixture(scope="module")
def sets() -> dict[str, list[Scenario]]:
    return {f: generate_set(f, STATS_COUNT, seed=0) for f in FLAVOURS}


def _checked(sets) -> list[Scenario]:
    return [s for f in FLAVOURS for s in sets[f][:CHECK_COUNT]]


def _boxes(t, step: int) -> shapely.Geometry:
    c, s = np.cos(t.heading[step]), np.sin(t.heading[step])
    hl, hw = 0.5 * t.length[step], 0.5 * t.width[step]
    local = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    world = local @ np.array([[c, s], [-s, c]]) + [t.x[step], t.y[step]]
    return shapely.Polygon(world)


def _lane_surface(s: Scenario) -> shapely.Geometry:
    parts = [
        shapely.LineString(lane.centerline).buffer(float(lane.width.mean()) / 2, cap_style="flat")
        for lane in s.map.lanes
        if len(lane.centerline) > 1
    ]
    surface = shapely.union_all(parts)
    shapely.prepare(surface)
    return surface


def test_same_seed_same_scenario_other_seed_differs():
    a = generate_scenario("womd-like", 3, index=5)
    b = generate_scenario("womd-like", 3, index=5)
    assert a == b and a.content_hash() == b.content_hash()
    assert generate_scenario("womd-like", 4, index=5).content_hash() != a.content_hash()
    assert generate_scenario("womd-like", 3, index=6).content_hash() != a.content_hash()
    assert generate_set("womd-like", 3, seed=3)[2] == generate_scenario("womd-like", 3, index=2)


def test_fields_ids_and_durations(sets):
    for flavour, steps in (("womd-like", 91), ("nuplan-like", 150)):
        s = sets[flavour][17]
        assert s.dataset == f"synthetic-{flavour}"
        assert s.scenario_id == f"synth-{flavour}-000017-s0"
        assert s.dt_s == 0.1 and s.num_steps == steps
        assert all(t.num_steps == steps for t in s.tracks)
        assert s.ego.fully_valid and s.ego.object_type is ObjectType.VEHICLE
        validate_scenario(s)
    assert len({s.scenario_id for s in sets["womd-like"]}) == STATS_COUNT


def test_unknown_flavour_and_bad_seed_are_refused():
    with pytest.raises(ValueError, match="flavour"):
        generate_set("argoverse-like", 2, seed=0)
    with pytest.raises(ValueError, match="seed"):
        generate_scenario("womd-like", -1)


def test_statistics_match_the_study_within_ten_percent(sets):
    table = stats_table(sets)
    targets = study_targets()
    for flavour, study in (("womd-like", "womd"), ("nuplan-like", "nuplan")):
        row = table.loc[flavour]
        assert row["count"] == STATS_COUNT
        for key in ("vehicles", "ego_track_length_m", "intersection_ratio", "pedestrians"):
            want = targets[study][key]
            assert abs(row[key] - want) <= 0.10 * want, f"{flavour} {key}: {row[key]:.2f} vs study {want}"
    assert table.loc["womd-like", "duration_s"] == pytest.approx(9.0)
    assert table.loc["nuplan-like", "duration_s"] == pytest.approx(14.9)


def test_map_topology_is_consistent(sets):
    three_way = four_way = 0
    for s in _checked(sets):
        lanes = {lane.id: lane for lane in s.map.lanes}
        assert len(lanes) == len(s.map.lanes)
        for lane in s.map.lanes:
            for nxt in lane.exit_lanes:
                assert lane.id in lanes[nxt].entry_lanes, (s.scenario_id, lane.id, nxt)
                assert np.hypot(*(lanes[nxt].centerline[0] - lane.centerline[-1])) < 1e-6
            for prev in lane.entry_lanes:
                assert lane.id in lanes[prev].exit_lanes
            if lane.is_intersection:
                assert lane.entry_lanes and lane.exit_lanes
                assert not lanes[lane.entry_lanes[0]].is_intersection
            step = np.hypot(*np.diff(lane.centerline, axis=0).T)
            assert step.max() <= 2.0 and step.min() > 0.2
            assert 3.2 <= lane.width.min() and lane.width.max() <= 3.8
            assert 5.0 <= lane.speed_limit_mps <= 22.5
            assert lane.has_connectivity
            heading = _mean_heading(lane.centerline)
            for other in lane.left_neighbors + lane.right_neighbors:
                assert abs(np.angle(np.exp(1j * (_mean_heading(lanes[other].centerline) - heading)))) < 0.3
        assert s.map.road_edges and s.map.road_lines
        ways = _ways(s)
        three_way += ways.count(3)
        four_way += ways.count(4)
        if s.dataset == "synthetic-nuplan-like":
            assert all(lane.polygon is not None for lane in s.map.lanes if not lane.is_intersection)
    assert three_way > 0 and four_way > 0


def _mean_heading(p: np.ndarray) -> float:
    d = np.diff(p, axis=0)
    return float(np.arctan2(d[:, 1].sum(), d[:, 0].sum()))


def _ways(s: Scenario) -> list[int]:
    """Approaches per intersection: connected intersection lanes, their roads' outward directions clustered."""
    lanes = {lane.id: lane for lane in s.map.lanes}
    parent: dict[str, str] = {}

    def find(a: str) -> str:
        while parent.setdefault(a, a) != a:
            a = parent[a]
        return a

    inter = [lane for lane in s.map.lanes if lane.is_intersection]
    for lane in inter:
        for other in lane.entry_lanes + lane.exit_lanes:
            parent[find(lane.id)] = find(other)
    outward: dict[str, set[float]] = {}
    for lane in inter:
        group = outward.setdefault(find(lane.id), set())
        for prev in lane.entry_lanes:
            d = np.diff(lanes[prev].centerline[-3:], axis=0).sum(axis=0)
            group.add(float(np.arctan2(-d[1], -d[0])))
        for nxt in lane.exit_lanes:
            d = np.diff(lanes[nxt].centerline[:3], axis=0).sum(axis=0)
            group.add(float(np.arctan2(d[1], d[0])))
    out = []
    for angles in outward.values():
        ang = np.sort(np.array(sorted(angles)))
        gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
        out.append(int((gaps > 0.5).sum()))
    return out


def test_no_two_vehicles_overlap_and_nothing_touches_the_ego(sets):
    for s in _checked(sets):
        others = [t for t in s.tracks if t.id != s.ego_id]
        for step in range(s.num_steps):
            live = [t for t in s.tracks if t.valid[step]]
            boxes = [_boxes(t, step) for t in live]
            tree = shapely.STRtree(boxes)
            i, j = tree.query(boxes, predicate="intersects")
            for a, b in zip(i, j):
                if a >= b:
                    continue
                ta, tb = live[a], live[b]
                pair_vehicles = ta.object_type is ObjectType.VEHICLE and tb.object_type is ObjectType.VEHICLE
                if pair_vehicles or s.ego_id in (ta.id, tb.id):
                    area = boxes[a].intersection(boxes[b]).area
                    assert area < 1e-9, f"{s.scenario_id} step {step}: {ta.id} overlaps {tb.id} ({area:.3f} m2)"
        assert others


def test_ego_drives_on_lanes_with_plausible_kinematics(sets):
    for s in _checked(sets):
        ego = s.ego
        inside = shapely.contains_xy(_lane_surface(s), ego.x, ego.y)
        assert inside.mean() >= 0.99, f"{s.scenario_id}: ego on lanes {inside.mean():.3f}"
        dt = s.dt_s
        v = np.hypot(np.diff(ego.x), np.diff(ego.y)) / dt
        assert v.max() <= 23.0
        assert np.abs(np.diff(v) / dt).max() <= 4.0, s.scenario_id
        moving = v > 1.0
        travel = np.arctan2(np.diff(ego.y), np.diff(ego.x))
        err = np.angle(np.exp(1j * (travel - ego.heading[:-1])))
        assert np.abs(err[moving]).max() < 0.15


def test_velocities_match_position_differences(sets):
    for s in _checked(sets):
        for t in s.tracks:
            both = t.valid[1:] & t.valid[:-1]
            if not both.any():
                continue
            dx = np.diff(t.x)[both] / s.dt_s
            mid_vx = 0.5 * (t.vx[1:] + t.vx[:-1])[both]
            assert np.abs(dx - mid_vx).max() < 1.0, (s.scenario_id, t.id)


def test_tracks_look_like_logs(sets):
    womd = sets["womd-like"][:CHECK_COUNT]
    late = early = parked = vehicles = 0
    for s in womd:
        for t in s.tracks:
            late += not t.valid[0]
            early += not t.valid[-1]
            if t.object_type is ObjectType.VEHICLE and t.id != s.ego_id:
                vehicles += 1
                parked += bool(t.valid.any() and np.ptp(t.x[t.valid]) + np.ptp(t.y[t.valid]) < 0.01)
            if t.object_type is ObjectType.VEHICLE:
                assert 3.5 <= t.mean_length_m() <= 12.0 and 1.6 <= t.mean_width_m() <= 2.7
            if t.object_type is ObjectType.PEDESTRIAN:
                assert t.mean_length_m() <= 0.8
    assert late > 0 and early > 0
    assert 0.35 <= parked / vehicles <= 0.65


def test_pedestrians_keep_mostly_off_the_lanes(sets):
    on = total = 0
    for s in _checked(sets):
        surface = _lane_surface(s)
        for t in s.tracks:
            if t.object_type is ObjectType.PEDESTRIAN:
                inside = shapely.contains_xy(surface, t.x[t.valid], t.y[t.valid])
                on += int(inside.sum())
                total += int(t.valid.sum())
    assert total > 0 and on / total < 0.2
