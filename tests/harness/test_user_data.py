"""User data (--womd/--nuplan): a deterministic split of real files; a bad file is reported and dropped."""

from __future__ import annotations

import json

from srpl_sumo.harness.cells import Cell, cell_dir, execute_cell, run_cell


def test_real_scenarios_split_and_bad_file_reported(shared_scenarios, tmp_path):
    data = tmp_path / "womd"
    data.mkdir()
    for f in sorted((shared_scenarios / "womd_scenarionet").glob("*.pkl")):
        (data / f.name).symlink_to(f)
    (data / "sd_broken.pkl").write_bytes(b"not a pickle")
    cell = Cell("data-womd", "data", {"dataset": "womd", "source": str(data), "train_count": 5, "val_count": 1,
                                      "split_seed": 3})
    splits = []
    for run in ("a", "b"):
        res = run_cell(execute_cell, cell, str(tmp_path / run), {"cache_root": str(tmp_path / "nets")})
        assert res["ok"], res
        splits.append(json.loads((cell_dir(tmp_path / run, "data-womd") / "split.json").read_text()))
    split = splits[0]
    assert splits[1] == split  # deterministic from the seed
    assert len(split["val"]) == 1 and len(split["train"]) == 1  # only what the folder holds
    assert not set(split["val"]) & set(split["train"])
    assert [f["path"].endswith("sd_broken.pkl") for f in split["failed"]] == [True]
    assert "sd_broken.pkl" in split["failed"][0]["error"] and "\n" not in split["failed"][0]["error"]
    stats = (cell_dir(tmp_path / "a", "data-womd") / "stats.csv").read_text()
    assert stats.startswith("set,count,vehicles")
