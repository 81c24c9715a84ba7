"""`srpl-sumo export`: ScenarioNet folders MetaDrive 0.4.3 loads; round trip; MetaDrive loads and drives a GPUDrive scene."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from srpl_sumo.cli import main as cli_main
from srpl_sumo.scenario import find_scenario_files, load
from srpl_sumo.scenario.export import MANIFEST_FILE, export_scenarios, trim_to_ego_start
from srpl_sumo.scenario.io import iter_scenarios
from srpl_sumo.scenario.safe_pickle import restricted_load
from srpl_sumo.utils.peers import find_peer_python

ROOT = Path(__file__).resolve().parents[2]
LATE_EGO = "tfrecord-00017-of-00150_c0d981c0139dfecd.json"  # its rule-chosen ego enters at a later step


def test_scenarionet_export_reads_back_as_the_same_model(shared_scenarios, tmp_path):
    files = find_scenario_files([shared_scenarios / "womd_scenarionet", shared_scenarios / "nuscenes_scenarionet"])
    report = export_scenarios(iter_scenarios(files), tmp_path)
    assert not report.refused and len(report.written) == len(files) == 8
    back = {s.scenario_id: s for s in (load(tmp_path / w["file"]) for w in report.written)}
    for f in files:
        s = load(f)
        assert back[s.scenario_id] == s, f
        assert back[s.scenario_id].content_hash() == s.content_hash()


def test_summary_and_mapping_hold_what_metadrive_reads(shared_scenarios, tmp_path):
    report = export_scenarios(iter_scenarios([shared_scenarios / "womd_gpudrive"]), tmp_path)
    summary = restricted_load(tmp_path / "dataset_summary.pkl")
    mapping = restricted_load(tmp_path / "dataset_mapping.pkl")
    assert list(summary) == [w["file"] for w in report.written] and set(mapping) == set(summary)
    assert all(v == "" for v in mapping.values())
    for name, md in summary.items():
        assert name.startswith("sd_") and name.endswith(".pkl")
        raw = restricted_load(tmp_path / name)
        assert {"tracks", "version", "id", "dynamic_map_states", "map_features", "length", "metadata"} <= set(raw)
        assert {"metadrive_processed", "coordinate", "ts", "sdc_id", "scenario_id"} <= set(md)
        assert md["ts"].shape == (raw["length"],)
        ego = raw["tracks"][md["sdc_id"]]["state"]
        assert ego["valid"][0], name  # MetaDrive places the ego at the log's first step
        assert all("stop_point" not in s or s["stop_point"] is not None for s in raw["dynamic_map_states"].values())


def test_late_ego_starts_the_exported_scene(shared_scenarios):
    s = load(shared_scenarios / "womd_gpudrive" / LATE_EGO)
    first = int(np.flatnonzero(s.ego.valid)[0])
    assert first > 0
    cut, step = trim_to_ego_start(s)
    assert step == first and cut.num_steps == s.num_steps - first and cut.ego.valid[0]
    np.testing.assert_array_equal(cut.ego.x, s.ego.x[first:])
    assert all(len(light["states"]) == cut.num_steps for light in cut.traffic_lights)


def test_a_masked_step_inside_the_ego_log_no_longer_cuts_metadrives_route(shared_scenarios, tmp_path):
    """MetaDrive's ego route is every position of the ego's track up to the first jump over 100 m
    (parse_full_trajectory); a masked zero inside the log cut it to a stub. The export fills the masked samples,
    so that route is the logged path this project follows, and the logged samples and `valid` stay as they were."""
    from srpl_sumo.env.prepare import ego_log, reference_path

    s, _ = trim_to_ego_start(load(shared_scenarios / "womd_gpudrive" / LATE_EGO))
    ego = s.ego
    logged = np.flatnonzero(ego.valid)
    assert (~ego.valid[logged[0]:logged[-1] + 1]).any()  # the scene has a gap inside its log
    export_scenarios(iter_scenarios([shared_scenarios / "womd_gpudrive" / LATE_EGO]), tmp_path)
    summary = restricted_load(tmp_path / "dataset_summary.pkl")
    name = next(iter(summary))
    track = restricted_load(tmp_path / name)["tracks"][summary[name]["sdc_id"]]["state"]
    np.testing.assert_array_equal(track["valid"], ego.valid)
    np.testing.assert_array_equal(track["position"][logged, 0], ego.x[logged])
    xy = track["position"][:, :2]
    jumps = np.hypot(*np.diff(xy, axis=0).T)
    cut = int(np.flatnonzero(jumps > 100)[0]) + 1 if (jumps > 100).any() else len(xy)
    route_m = float(jumps[:cut - 1].sum())
    assert route_m == pytest.approx(reference_path(ego_log(s)[0]).length_m, rel=1e-3, abs=0.5)


def test_cli_refuses_bad_files_in_one_line_and_goes_on(shared_scenarios, tmp_path, capsys):
    bad = tmp_path / "in" / "broken.json"
    bad.parent.mkdir()
    bad.write_text('{"objects": 3}')
    good = shared_scenarios / "womd_scenarionet"
    rc = cli_main(["export", str(bad), str(good), "--synthetic", "womd-like:1:0", "--synthetic", "nope",
                   "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 2 and err[0].startswith(str(bad)) and "synthetic" in err[1]
    manifest = json.loads((tmp_path / "out" / MANIFEST_FILE).read_text())
    assert len(manifest["written"]) == 3 and len(manifest["refused"]) == 2
    assert len(restricted_load(tmp_path / "out" / "dataset_summary.pkl")) == 3


MD_PEER = find_peer_python("metadrive")


@pytest.mark.skipif(MD_PEER is None, reason="MetaDrive venv absent (find_peer_python('metadrive') is None)")
def test_metadrive_loads_an_exported_gpudrive_scene_and_drives_it(shared_scenarios, tmp_path):
    export_scenarios(iter_scenarios([shared_scenarios / "womd_gpudrive" / LATE_EGO]), tmp_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    replay = subprocess.run([str(MD_PEER), str(ROOT / "benchmarks" / "peers" / "metadrive_replay_side.py"), str(tmp_path)],
                            capture_output=True, text=True, timeout=600, env=env, check=False)
    row = json.loads(replay.stdout.splitlines()[-1])
    assert "error" not in row, row
    assert row["steps_replayed"] == row["ego_last_valid_step"] > 50 and row["end_error_m"] < 0.5
    script = ("import json, numpy as np\n"
              "from srpl_sumo.integrations.metadrive import MetaDriveScenarioEnv\n"
              f"env = MetaDriveScenarioEnv({str(tmp_path)!r})\n"
              "obs, _ = env.reset(options={'scenario_index': 0, 'max_steps': 40})\n"
              "n, costs = 0, []\n"
              "while True:\n"
              "    obs, r, tm, tc, info = env.step(np.array([0.0, 0.6], np.float32))\n"
              "    n += 1; costs.append(info['cost'])\n"
              "    if tm or tc: break\n"
              "env.close()\n"
              "print(json.dumps({'n': n, 'shape': list(obs.shape), 'cost_types': sorted({type(c).__name__ for c in costs}),"
              " 'episode_summary': info['episode_summary']}))\n")
    drive = subprocess.run([str(MD_PEER), "-c", script], capture_output=True, text=True, timeout=600, env=env, check=False)
    assert drive.returncode == 0, drive.stderr[-2000:]
    out = json.loads(drive.stdout.splitlines()[-1])
    assert out["shape"] == [161] and out["cost_types"] == ["float"]
    assert 1 <= out["n"] <= 40 and out["episode_summary"]["length"] == out["n"]
    assert out["episode_summary"]["outcome"] in ("success", "out_of_road", "crash", "time_out")
    assert out["episode_summary"]["route_completion"] > 0.0  # throttle moved it along its route (MetaDrive lets RC pass 1)
    # the reward terms, read from the state MetaDrive's reward function read, sum to its return
    terms = {k: v for k, v in out["episode_summary"].items() if k.startswith("sum_reward_")}
    assert len(terms) == 7 and sum(terms.values()) == pytest.approx(out["episode_summary"]["reward"], abs=1e-6)
    assert terms["sum_reward_progress"] > 0.0

