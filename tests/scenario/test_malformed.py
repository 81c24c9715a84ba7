"""Broken inputs: each kind gets one line `PATH: FIELD: reason` as a ScenarioError, and nothing runs."""

from __future__ import annotations

import copy
import json
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from srpl_sumo.scenario import ScenarioError, iter_scenarios, load, write_tfrecord
from srpl_sumo.scenario.safe_pickle import restricted_load

BASE = "nuscenes_scenarionet/sd_nuscenes_v1.0-mini_scene-0757.pkl"
BASE_JSON = "womd_gpudrive/tfrecord-ab2a72c63f8fd589.json"


class _RunsCommand:
    """A pickle payload that would create the marker file if it were ever unpickled normally."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def base(shared_scenarios):
    return restricted_load(shared_scenarios / BASE)


@pytest.fixture(scope="module")
def base_json(shared_scenarios):
    return json.loads((shared_scenarios / BASE_JSON).read_text())


def _edit_pickle(base, edit):
    d = copy.deepcopy(base)
    edit(d)
    return pickle.dumps(d, protocol=4)


def _ego_state(d):
    return d["tracks"]["ego"]["state"]


def _set(state, key, value):
    state[key] = value


def _json_bytes(base_json, edit):
    d = copy.deepcopy(base_json)
    edit(d)
    return json.dumps(d).encode()


def _cases(base, base_json, tmp_path, shared):
    real = (shared / BASE).read_bytes()
    first_lane = next(k for k, f in base["map_features"].items() if f["type"].startswith("LANE"))
    good_tf = write_tfrecord([load(shared / BASE_JSON)], tmp_path / "good.tfrecord").read_bytes()
    corrupt = bytearray(good_tf)
    corrupt[len(corrupt) // 2] ^= 0xFF
    return {
        "empty": (b"", "file"),
        "truncated_pickle": (real[: len(real) // 2], "pickle"),
        "random_bytes": (bytes(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8)), "file"),
        "refused_class": (pickle.dumps({"x": __import__("collections").Counter("ab")}), "pickle class"),
        "top_not_dict": (pickle.dumps([1, 2, 3]), "scenario"),
        "missing_ego": (_edit_pickle(base, lambda d: d["metadata"].pop("sdc_id")), "metadata.sdc_id"),
        "ego_not_a_track": (_edit_pickle(base, lambda d: d["metadata"].update(sdc_id="ghost")), "metadata.sdc_id"),
        "ego_never_valid": (_edit_pickle(base, lambda d: _set(_ego_state(d), "valid", np.zeros(201))),
                            "tracks[ego].valid"),
        "ego_too_short": (_edit_pickle(base, lambda d: _set(_ego_state(d), "valid", np.r_[np.ones(10), np.zeros(191)])),
                          "tracks[ego].valid"),
        "nan_coordinate": (_edit_pickle(base, lambda d: _ego_state(d)["position"].__setitem__((5, 0), np.nan)),
                           "tracks[ego].x"),
        "absurd_coordinate": (_edit_pickle(base, lambda d: _ego_state(d)["position"].__setitem__((5, 1), 3e9)),
                              "tracks[ego].y"),
        "mismatched_lengths": (_edit_pickle(base, lambda d: _set(_ego_state(d), "heading", np.zeros(150))),
                               "tracks[ego].state.heading"),
        "wrong_type_position": (_edit_pickle(base, lambda d: _set(_ego_state(d), "position", "north")),
                                "tracks[ego].state.position"),
        "wrong_type_lane_points": (_edit_pickle(base, lambda d: d["map_features"][first_lane].update(polyline=[["a", "b"]])),
                                   f"map_features[{first_lane}].polyline"),
        "no_usable_lanes": (_edit_pickle(base, lambda d: d.update(map_features={k: f for k, f in d["map_features"].items()
                                                                                if not f["type"].startswith("LANE")})),
                            "map.lanes"),
        "ego_is_pedestrian": (_edit_pickle(base, lambda d: d["tracks"]["ego"].update(type="PEDESTRIAN")), "ego_id"),
        "json_syntax": (b'{"objects": [1, 2,', "json"),
        "json_objects_wrong_type": (_json_bytes(base_json, lambda d: d.update(objects={"a": 1})), "objects"),
        "json_ego_index_out_of_range": (_json_bytes(base_json, lambda d: d.update(metadata={"sdc_track_index": 999})),
                                        "metadata.sdc_track_index"),
        "json_valid_wrong_type": (_json_bytes(base_json, lambda d: d["objects"][0].update(valid=["yes"] * 91)),
                                  "objects[0].valid"),
        "tfrecord_truncated": (good_tf[: len(good_tf) - 100], "record[0]"),
        "tfrecord_bad_crc": (bytes(corrupt), "record[0].data"),
        "text_file": (b"just some notes\n", "file"),
    }


def test_each_broken_kind_gives_one_line_naming_file_and_field(base, base_json, tmp_path, shared_scenarios):
    cases = _cases(base, base_json, tmp_path, shared_scenarios)
    assert len(cases) >= 15
    for kind, (data, field) in cases.items():
        path = tmp_path / f"{kind}.pkl"
        path.write_bytes(data)
        with pytest.raises(ScenarioError) as info:
            load(path)
        msg = str(info.value)
        assert "\n" not in msg, kind
        assert msg.startswith(f"{path}: {field}:"), (kind, msg)
        assert info.value.__cause__ is None, kind


def test_command_payload_is_refused_and_nothing_runs(tmp_path):
    marker = tmp_path / "marker"
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps(_RunsCommand(str(marker))))
    with pytest.raises(ScenarioError, match=r"pickle class: refused class (posix|os|nt)\.system"):
        load(path)
    assert not marker.exists()
    gadget = tmp_path / "gadget.pkl"  # a builtin that is not data
    gadget.write_bytes(b"\x80\x04cbuiltins\neval\n\x8c\x0bprint('hi')\x85R.")
    with pytest.raises(ScenarioError, match="refused class builtins.eval"):
        load(gadget)


def test_batch_goes_on_and_cli_reports_one_line_each(base, base_json, tmp_path, shared_scenarios):
    cases = _cases(base, base_json, tmp_path, shared_scenarios)
    folder = tmp_path / "batch"
    folder.mkdir()
    for kind, (data, _) in cases.items():
        (folder / f"{kind}.pkl").write_bytes(data)
    marker = tmp_path / "marker"
    (folder / "evil.pkl").write_bytes(pickle.dumps(_RunsCommand(str(marker))))
    good = folder / "good.json"
    good.write_text((shared_scenarios / BASE_JSON).read_text())
    results = list(iter_scenarios([folder]))
    assert sum(not isinstance(s, ScenarioError) for _, s in results) == 1
    assert len(results) == len(cases) + 2
    proc = subprocess.run([sys.executable, "-m", "srpl_sumo.cli", "validate", str(folder)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 1
    errors = proc.stderr.strip().splitlines()
    assert len(errors) == len(cases) + 1
    assert "Traceback" not in proc.stderr
    assert all(line.startswith(str(folder)) for line in errors)
    assert proc.stdout.strip().splitlines() == [line for line in proc.stdout.strip().splitlines() if ": ok: " in line]
    assert len(proc.stdout.strip().splitlines()) == 1
    assert not marker.exists()
