"""The scenario stage's command-line contract: validate, stats, render, generate."""

from __future__ import annotations

import json
import pickle

from srpl_sumo.cli import main
from srpl_sumo.scenario import load_all


def test_validate_real_folder_one_line_per_scenario(shared_scenarios, capsys):
    assert main(["validate", str(shared_scenarios)]) == 1  # scene-0553's ego stands still all scene
    out = capsys.readouterr()
    lines = out.out.strip().splitlines()
    assert len(lines) == 17 and all(": ok: " in line for line in lines)
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "scene-0553" in err[0] and "parked ego" in err[0] and "[screened out]" in err[0]


def test_validate_mixed_exit_1_and_one_stderr_line(shared_scenarios, tmp_path, capsys):
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(pickle.dumps({"metadata": {}, "tracks": {}}))
    good = shared_scenarios / "womd_gpudrive" / "tfrecord-ab2a72c63f8fd589.json"
    assert main(["validate", str(good), str(bad), str(tmp_path / "missing.pkl")]) == 1
    out = capsys.readouterr()
    assert len(out.out.strip().splitlines()) == 1
    err = out.err.strip().splitlines()
    assert len(err) == 2
    assert err[0].startswith(f"{bad}: metadata.sdc_id: missing ego")
    assert err[1].startswith(f"{tmp_path / 'missing.pkl'}: ")


def test_stats_json_per_set_and_overall(shared_scenarios, capsys):
    assert main(["stats", str(shared_scenarios), "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert set(table) >= {"womd_scenarionet", "nuscenes_scenarionet", "womd_gpudrive", "all"}
    assert table["all"]["count"] == 18


def test_render_real_scenario(shared_scenarios, tmp_path, capsys):
    out = tmp_path / "scene.png"
    assert main(["render", str(shared_scenarios / "womd_gpudrive" / "tfrecord-ab2a72c63f8fd589.json"),
                 "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["render", str(tmp_path / "nope.pkl"), "--out", str(out)]) == 1
    assert capsys.readouterr().err.strip().count("\n") == 0


def test_generate_writes_a_loadable_dataset_folder(tmp_path, capsys):
    from srpl_sumo.scenario import synthetic

    out = tmp_path / "gen"
    assert main(["generate", "--flavour", "womd-like", "--count", "2", "--seed", "3", "--out", str(out)]) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) == 2
    assert (out / "dataset_summary.pkl").is_file()
    assert load_all([out]) == synthetic.generate_set("womd-like", 2, 3)
    assert main(["validate", str(out)]) == 0
