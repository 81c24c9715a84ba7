"""Readers on the 18 real scenarios: every file loads and validates, quirks handled as documented."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from srpl_sumo.scenario import LaneType, ObjectType, find_scenario_files, load, load_all
from srpl_sumo.scenario.safe_pickle import restricted_load
from srpl_sumo.scenario.tfrecord import _crc_register_slow, crc32c


@pytest.fixture(scope="module")
def real(shared_scenarios):
    files = find_scenario_files([shared_scenarios])
    return {f.name: load(f) for f in files}


def test_all_real_files_found_load_and_validate(shared_scenarios, real):
    assert len(real) == 18
    for s in real.values():
        assert s.ego.object_type is ObjectType.VEHICLE
        assert s.dt_s == pytest.approx(0.1)
        assert s.dataset in ("womd", "nuscenes")
        assert all(isinstance(t.id, str) for t in s.tracks)
        assert len({t.num_steps for t in s.tracks}) == 1
        assert any(lane.length_m > 1 for lane in s.map.lanes)


def test_womd_pickle_lanes_connectivity_width_speed_lights(shared_scenarios, real):
    s = real["sd_training.tfrecord-00000-of-01000_2a1e44d405a6833f.pkl"]
    lane = s.map.lane("144")
    assert lane.entry_lanes == ("258", "217") and lane.exit_lanes == ("206", "218")
    assert lane.right_neighbors == ("221",) and lane.left_neighbors == ()
    assert lane.has_connectivity and not lane.is_intersection
    assert lane.speed_limit_mps == pytest.approx(35 * 0.44704)
    raw = restricted_load(shared_scenarios / "womd_scenarionet" / "sd_training.tfrecord-00000-of-01000_2a1e44d405a6833f.pkl")
    half = raw["map_features"]["144"]["width"].astype(float)
    assert lane.width[1] == pytest.approx(half[1].sum())
    assert lane.width.min() >= 2.5 and lane.width.max() <= 5.0
    assert any(la.is_intersection for la in s.map.lanes)
    assert s.ego_id == "1629" and not s.ego_chosen_by_rule
    assert len(s.traffic_lights) == 8
    light = next(x for x in s.traffic_lights if x["lane_id"] == "226")
    assert light["states"][35] == "stop" and light["states"][0] == "unknown" and len(light["states"]) == 91
    assert light["stop_point"] == pytest.approx((3003.271, -3205.9023), abs=1e-3)
    assert len(s.map.crosswalks) == 16 and len(s.map.road_edges) == 51
    assert {p.kind for p in s.map.other_areas} == {"DRIVEWAY", "SPEED_BUMP"}


def test_all_zero_womd_width_falls_back_to_default(shared_scenarios):
    path = shared_scenarios / "womd_scenarionet" / "sd_training.tfrecord-00000-of-01000_2a1e44d405a6833f.pkl"
    raw = restricted_load(path)
    zero_ids = [k for k, f in raw["map_features"].items() if f["type"].startswith("LANE") and not f["width"].any()]
    assert zero_ids
    s = load(path)
    for k in zero_ids:
        assert np.all(s.map.lane(str(k)).width == 3.5)


def test_nuscenes_lanes_xy_only_polygon_and_connectors(shared_scenarios, real):
    path = shared_scenarios / "nuscenes_scenarionet" / "sd_nuscenes_v1.0-mini_scene-0757.pkl"
    raw = restricted_load(path)
    s = real[path.name]
    assert s.dataset == "nuscenes" and s.ego_id == "ego"
    for k, f in raw["map_features"].items():
        if not f["type"].startswith("LANE"):
            continue
        lane = s.map.lane(k)
        assert np.array_equal(lane.centerline, np.asarray(f["polyline"], float)[:, :2])
        assert not lane.has_connectivity
        assert lane.is_intersection == ("polygon" not in f)
        assert (lane.polygon is None) == ("polygon" not in f)
        assert 2.5 <= lane.width[0] <= 5.0 and np.all(lane.width == lane.width[0])
        assert lane.speed_limit_mps == pytest.approx(13.4)
    cones = [t for t in s.tracks if raw["tracks"][t.id]["type"] in ("TRAFFIC_CONE", "TRAFFIC_BARRIER")]
    assert all(t.object_type is ObjectType.OTHER for t in cones)


def test_gpudrive_degrees_converted_and_ego_rule(shared_scenarios, real):
    for name, s in real.items():
        if s.metadata.get("source_format") != "gpudrive":
            continue
        assert all(not lane.has_connectivity and lane.lane_type is LaneType.SURFACE_STREET for lane in s.map.lanes)
        errors = []
        for t in s.tracks:
            m = t.valid & (t.speed > 3) & (t.object_type is ObjectType.VEHICLE)
            d = np.arctan2(t.vy[m], t.vx[m])
            errors.append(np.abs((t.heading[m] - d + math.pi) % (2 * math.pi) - math.pi))
            assert np.all(np.abs(t.heading) <= math.pi)
        assert np.concatenate(errors).mean() < 0.1, name
        if s.ego_chosen_by_rule:
            ego = s.ego
            assert ego.object_type is ObjectType.VEHICLE and ego.valid.sum() >= 21  # choose_ego's rule
            assert ego.path_length_m() >= 5.0  # a moving ego, never a parked one when a vehicle moves
    units = {n: s.metadata["heading_unit"] for n, s in real.items() if s.metadata.get("source_format") == "gpudrive"}
    assert units["tfrecord-00001-of-00150_c9bbd79edc48bbcb.json"] == "deg"
    assert units["tfrecord-00000-of-00150_b065dcb23730589b.json"] == "rad"
    ruled = real["tfrecord-00003-of-01000_109.json"]
    assert ruled.ego_chosen_by_rule and ruled.scenario_id == "tfrecord-00003-of-01000_109"
    named = real["tfrecord-00000-of-00150_b065dcb23730589b.json"]
    assert not named.ego_chosen_by_rule and named.ego_id == "8045"


def test_masked_samples_are_zeroed(real):
    s = real["tfrecord-00001-of-00150_b5f53fa2db40a6b4.json"]  # the file marks them with -10000
    for t in s.tracks:
        assert np.all(t.x[~t.valid] == 0) and np.all(t.heading[~t.valid] == 0)


def test_with_ego_gives_further_tasks(real):
    s = real["sd_training.tfrecord-00000-of-01000_8a346109094cd5aa.pkl"]
    others = [i for i in s.ego_candidates() if i != s.ego_id]
    assert others
    task = s.with_ego(others[0])
    assert task.ego_id == others[0] and task.scenario_id.endswith(f"@{others[0]}")


def test_format_is_chosen_by_content_not_name(shared_scenarios, tmp_path):
    src = shared_scenarios / "nuscenes_scenarionet" / "sd_nuscenes_v1.0-mini_scene-0757.pkl"
    disguised = tmp_path / "scene.json"
    shutil.copyfile(src, disguised)
    assert load(disguised) == load(src)
    src_json = shared_scenarios / "womd_gpudrive" / "tfrecord-ab2a72c63f8fd589.json"
    shutil.copyfile(src_json, tmp_path / "noext")
    assert load(tmp_path / "noext") == load(src_json)
    assert len(load_all([tmp_path])) == 1  # folder search picks .json, not a name without suffix


def test_crc32c_check_value_and_fast_path():
    assert crc32c(b"123456789") == 0xE3069283
    rng = np.random.default_rng(0)
    for n in (0, 1, 4096, 4097, 70001):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert crc32c(data) == _crc_register_slow(0xFFFFFFFF, data) ^ 0xFFFFFFFF
