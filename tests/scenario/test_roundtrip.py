"""Round trips: real pickle -> model -> ScenarioNet pickle -> model and model -> TFRecord -> model are identical."""

from __future__ import annotations

import dataclasses
import struct

import numpy as np
import pytest

from srpl_sumo.scenario import (
    ScenarioError,
    find_scenario_files,
    load,
    load_all,
    write_scenarionet,
    write_scenarionet_dataset,
    write_tfrecord,
)
from srpl_sumo.scenario.tfrecord import iter_records
from srpl_sumo.scenario.womd_proto import MESSAGES


@pytest.fixture(scope="module")
def real(shared_scenarios):
    return [load(f) for f in find_scenario_files([shared_scenarios])]


def test_scenarionet_pickle_round_trip_identical(real, tmp_path):
    for i, s in enumerate(real):
        out = write_scenarionet(s, tmp_path / f"{i}.pkl")
        back = load(out)
        assert back == s, s.source_path
        assert back.content_hash() == s.content_hash()


def test_tfrecord_round_trip_identical_one_file_many_records(real, tmp_path):
    out = write_tfrecord(real, tmp_path / "all.tfrecord")
    back = load_all([out])
    assert len(back) == len(real)
    for a, b in zip(real, back):
        assert a == b, a.source_path
    with pytest.raises(ScenarioError, match="use load_all"):
        load(out)


def test_equality_is_not_vacuous(real):
    s = real[0]
    ego = s.ego
    moved = dataclasses.replace(ego, x=ego.x + np.where(ego.valid, 1e-9, 0.0))
    changed = dataclasses.replace(s, tracks=tuple(moved if t.id == ego.id else t for t in s.tracks))
    assert changed != s
    lane = s.map.lanes[0]
    wider = dataclasses.replace(s.map, lanes=(dataclasses.replace(lane, width=lane.width + 0.01),) + s.map.lanes[1:])
    assert dataclasses.replace(s, map=wider) != s


def test_tfrecord_holds_standard_womd_fields(real, tmp_path):
    s = next(x for x in real if x.scenario_id == "2a1e44d405a6833f")
    out = write_tfrecord([s], tmp_path / "one.tfrecord")
    (payload,) = list(iter_records(out))
    msg = MESSAGES["Scenario"]()
    msg.ParseFromString(payload)
    assert msg.scenario_id == s.scenario_id and len(msg.timestamps_seconds) == 91
    ego = msg.tracks[msg.sdc_track_index]
    assert ego.id == 1629 and ego.object_type == 1
    assert ego.states[50].center_x == s.ego.x[50]
    lane = next(f for f in msg.map_features if f.id == 144).lane
    assert list(lane.entry_lanes) == [258, 217] and lane.speed_limit_mph == pytest.approx(35.0)
    assert not any(st.HasField("srpl_heading") for st in ego.states)  # WOMD values fit float32 exactly
    header = out.read_bytes()[:8]
    assert struct.unpack("<Q", header)[0] == len(payload)


def test_dataset_folder_round_trip(real, tmp_path):
    subset = real[:3]
    write_scenarionet_dataset(subset, tmp_path / "ds")
    assert (tmp_path / "ds" / "dataset_summary.pkl").is_file() and (tmp_path / "ds" / "dataset_mapping.pkl").is_file()
    files = find_scenario_files([tmp_path / "ds"])
    assert len(files) == 3
    assert load_all([tmp_path / "ds"]) == subset


def test_synthetic_round_trip(tmp_path):
    from srpl_sumo.scenario import synthetic

    scenarios = synthetic.generate_set("nuplan-like", 2, 7)
    write_scenarionet_dataset(scenarios, tmp_path / "syn")
    write_tfrecord(scenarios, tmp_path / "syn.tfrecord")
    assert load_all([tmp_path / "syn"]) == scenarios
    assert load_all([tmp_path / "syn.tfrecord"]) == scenarios
