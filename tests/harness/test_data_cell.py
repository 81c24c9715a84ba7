"""The data cell on user data: TFRecord shards read record by record, a content-hashed split that does not
move a scenario between training and validation when files are added, conversion in worker processes."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from srpl_sumo.harness.cells import Cell, cell_dir, execute_cell, run_cell
from srpl_sumo.harness.data_cell import Item, content_place
from srpl_sumo.scenario import load, write_scenarionet, write_tfrecord
from srpl_sumo.scenario.synthetic import generate_scenario


def _ids(run_dir, split, part):
    return {load(p if p.startswith("/") else run_dir / p).scenario_id for p in split[part]}


def _run(run_dir, source, nets, jobs):
    cell = Cell("data-womd", "data", {"dataset": "womd", "source": str(source), "train_count": 3, "val_count": 2,
                                      "split_seed": 0})
    res = run_cell(execute_cell, cell, str(run_dir), {"cache_root": str(nets), "data_jobs": jobs})
    assert res["ok"], res
    return json.loads((cell_dir(run_dir, "data-womd") / "split.json").read_text())


@pytest.mark.slow
def test_shards_split_by_content_stable_when_files_are_added(tmp_path):
    src, nets = tmp_path / "womd", tmp_path / "nets"
    src.mkdir()
    write_tfrecord([generate_scenario("womd-like", 1, index=i) for i in range(6)], src / "training.tfrecord-00000")
    write_scenarionet(generate_scenario("womd-like", 1, index=6), src / "extra_0.pkl")
    first = _run(tmp_path / "a", src, nets, jobs=1)
    assert len(first["val"]) == 2 and len(first["train"]) == 3 and not first["failed"]
    assert all(p.startswith("cells/data-womd/scenarios/training.tfrecord-00000-") for p in first["val"]
               if "extra" not in p)  # records written out under the cell, so they travel with it
    stats = pd.read_csv(cell_dir(tmp_path / "a", "data-womd") / "stats.csv", index_col=0)
    assert stats.loc["womd", "count"] == 5
    for i in range(7, 11):
        write_scenarionet(generate_scenario("womd-like", 1, index=i), src / f"extra_{i}.pkl")
    second = _run(tmp_path / "b", src, nets, jobs=2)
    val_a, train_a = _ids(tmp_path / "a", first, "val"), _ids(tmp_path / "a", first, "train")
    val_b, train_b = _ids(tmp_path / "b", second, "val"), _ids(tmp_path / "b", second, "train")
    assert not val_a & train_b and not train_a & val_b  # nothing crossed over
    assert len(val_b) == 2 and len(train_b) == 3


def test_content_place_depends_on_bytes_and_seed_only(tmp_path):
    a, b = tmp_path / "a.pkl", tmp_path / "sub" / "b.pkl"
    b.parent.mkdir()
    write_scenarionet(generate_scenario("womd-like", 2, index=0), a)
    b.write_bytes(a.read_bytes())
    assert content_place(Item(str(a)), 0) == content_place(Item(str(b)), 0)  # renamed or moved: same place
    assert content_place(Item(str(a)), 0) != content_place(Item(str(a)), 1)
    assert 0.0 <= content_place(Item(str(a)), 0) < 1.0
