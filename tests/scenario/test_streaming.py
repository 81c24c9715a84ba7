"""Streaming TFRecord reading: record by record, offsets from headers only, the same scenarios as a whole read."""

from __future__ import annotations

import pytest

from srpl_sumo.scenario import ScenarioError, iter_scenarios, load_all, write_tfrecord
from srpl_sumo.scenario.synthetic import generate_scenario
from srpl_sumo.scenario.tfrecord import (
    iter_records,
    read_record_at,
    read_tfrecord_scenario,
    record_offsets,
    stream_records,
)


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("shard") / "training.tfrecord-00000-of-00001"
    write_tfrecord([generate_scenario("womd-like", 3, index=i) for i in range(3)], path)
    return path


def test_streamed_records_equal_whole_file_reading(shard):
    whole = list(iter_records(shard))
    assert list(stream_records(shard)) == whole and len(whole) == 3
    offsets = record_offsets(shard)
    assert offsets[0] == 0 and len(offsets) == 3
    assert [read_record_at(shard, o, i) for i, o in enumerate(offsets)] == whole
    ids = [s.scenario_id for _, s in iter_scenarios(shard)]
    assert ids == [s.scenario_id for s in load_all(shard)] == [f"synth-womd-like-{i:06d}-s3" for i in range(3)]
    assert read_tfrecord_scenario(shard, offsets[2], 2).scenario_id == ids[2]


def test_truncated_shard_names_the_record(shard, tmp_path):
    data = shard.read_bytes()
    cut = tmp_path / "cut.tfrecord"
    cut.write_bytes(data[: record_offsets(shard)[2] + 20])
    with pytest.raises(ScenarioError, match=r"cut.tfrecord: record\[2\]: truncated data"):
        record_offsets(cut)
    with pytest.raises(ScenarioError, match=r"record\[2\]: truncated data"):
        list(stream_records(cut))
    got = list(iter_scenarios(cut))  # the records before the cut are still read, then one error
    assert [isinstance(s, ScenarioError) for _, s in got] == [False, False, True]
    corrupt = bytearray(data)
    corrupt[record_offsets(shard)[1] + 30] ^= 0xFF
    bad = tmp_path / "bad.tfrecord"
    bad.write_bytes(bytes(corrupt))
    with pytest.raises(ScenarioError, match=r"record\[1\]\.data: CRC mismatch"):
        read_record_at(bad, record_offsets(bad)[1], 1)
