"""Presets, spec validation, and the run_matrix.py command line (parsing and narrowing only)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from srpl_sumo.harness import PRESETS, DatasetSpec, MatrixSpec

ROOT = Path(__file__).resolve().parents[2]


def _cli():
    spec = importlib.util.spec_from_file_location("run_matrix_cli", ROOT / "benchmarks" / "run_matrix.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_presets_follow_the_study():
    paper = PRESETS["paper"]
    assert paper.total_steps == 3_840_000 and paper.seeds == (0, 1, 2, 3)
    assert [(d.key, d.train_count, d.val_count) for d in paper.datasets] == [("womd", 5000, 1000),
                                                                              ("nuplan", 5000, 1000)]
    assert paper.hidden_sizes == (512, 256, 128) and paper.robustness_scenarios == 500
    assert paper.robustness_sigmas == (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
    assert paper.stabilisation_sigmas == (0.01, 0.1) and paper.stabilisation_observations == 100
    quick = PRESETS["quick"]
    assert len(quick.algos) == 5 and quick.srpl == (False, True) and len(quick.datasets) == 2
    assert all(d.synthetic for d in quick.datasets)


def test_workstation_sits_between_quick_and_paper_and_learning_presets_use_metadrive_rules():
    quick, work, paper = PRESETS["quick"], PRESETS["workstation"], PRESETS["paper"]
    assert work.algos == paper.algos and work.srpl == (False, True) and len(work.seeds) >= 2
    assert quick.total_steps < work.total_steps < paper.total_steps
    assert work.hidden_sizes == paper.hidden_sizes
    assert {quick.rules, work.rules, paper.rules} == {"metadrive"}


def test_spec_round_trips_and_hashes():
    spec = PRESETS["quick"]
    again = MatrixSpec.from_dict(spec.to_dict())
    assert again == spec and again.spec_hash() == spec.spec_hash()
    assert spec.narrowed(seeds=(1,)).spec_hash() != spec.spec_hash()


@pytest.mark.parametrize("change,message", [
    ({"algos": ("sac",)}, "MatrixSpec.algos"), ({"seeds": (0, 0)}, "MatrixSpec.seeds"),
    ({"total_steps": 0}, "MatrixSpec.total_steps"), ({"robustness_sigmas": (-0.1,)}, "MatrixSpec.robustness_sigmas"),
    ({"datasets": ()}, "MatrixSpec.datasets"), ({"traffic": "chaos"}, "MatrixSpec.traffic"),
    ({"rules": "carla"}, "MatrixSpec.rules")])
def test_spec_validation_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        PRESETS["smoke"].narrowed(**change)


def test_dataset_validation():
    with pytest.raises(ValueError, match="DatasetSpec.val_count"):
        DatasetSpec("womd", "synthetic", 10, 0)
    with pytest.raises(ValueError, match="DatasetSpec.key"):
        DatasetSpec("argoverse", "synthetic", 10, 5)
    assert DatasetSpec("argoverse", "/data/av2", 10, 5).title == "argoverse"


def test_cli_narrows_the_preset(tmp_path):
    cli = _cli()
    args = cli.build_parser().parse_args([])
    spec = cli.resolve_spec(args)
    assert spec == PRESETS["quick"] and cli.run_name(spec) == "quick"
    args = cli.build_parser().parse_args(["--preset", "smoke", "--algos", "cpo,p3o", "--seeds", "0,1",
                                          "--steps", "100", "--womd", str(tmp_path)])
    spec = cli.resolve_spec(args)
    assert spec.algos == ("cpo", "p3o") and spec.seeds == (0, 1) and spec.total_steps == 100
    assert spec.steps_per_epoch == 100 and spec.datasets[0].source == str(tmp_path.resolve())
    assert spec.datasets[1].synthetic
    limited = cli.resolve_spec(cli.build_parser().parse_args(["--cost-limit", "3"]))
    assert limited.train_overrides["cost_limit"] == 3.0 and limited.train_overrides["s2c"] == {"hidden": [128, 128]}
    assert cli.run_name(limited) != "quick"
    with pytest.raises(ValueError, match="--cost-limit"):
        cli.resolve_spec(cli.build_parser().parse_args(["--cost-limit", "-1"]))
    assert cli.run_name(spec) == f"smoke-{spec.spec_hash()}"


def test_cli_selects_the_task_rules():
    cli = _cli()
    spec = cli.resolve_spec(cli.build_parser().parse_args(["--preset", "smoke", "--rules", "metadrive"]))
    assert spec.rules == "metadrive" and spec.to_dict()["rules"] == "metadrive"
    assert spec.spec_hash() != PRESETS["smoke"].spec_hash() and cli.run_name(spec) != "smoke"
    assert cli.resolve_spec(cli.build_parser().parse_args(["--preset", "smoke"])).rules == "paper"
    old = {k: v for k, v in PRESETS["smoke"].to_dict().items() if k != "rules"}  # a spec.json from before the field
    assert MatrixSpec.from_dict(old) == PRESETS["smoke"]


def test_cli_rejects_unknown_algorithm(capsys):
    cli = _cli()
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["--algos", "cpo,sac"])
    assert "unknown algorithm(s) ['sac']" in capsys.readouterr().err


def test_cli_reports_bad_user_data_in_one_line(tmp_path, capsys):
    cli = _cli()
    missing = tmp_path / "nowhere"
    rc = cli.main(["--preset", "smoke", "--womd", str(missing), "--nuplan", str(missing), "--out",
                   str(tmp_path / "run"), "--workers", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1
    assert f"FAILED data-womd: ValueError: {missing}: --womd: no such file or folder" in err
    assert f"FAILED data-nuplan: ValueError: {missing}: --nuplan: no such file or folder" in err
    assert "cells not run because a cell they need failed" in err and "Traceback" not in err


def test_report_flag_writes_the_finished_cells_tables_and_runs_nothing(tmp_path, capsys):
    cli = _cli()
    out = tmp_path / "run"
    assert cli.main(["--preset", "smoke", "--report", "--out", str(out)]) == 2
    assert f"{out / 'spec.json'}: no matrix run in this directory" in capsys.readouterr().err
    out.mkdir()
    from srpl_sumo.utils.io import atomic_write_json

    atomic_write_json(out / "spec.json", PRESETS["smoke"].narrowed(total_steps=1200).to_dict())
    assert cli.main(["--preset", "smoke", "--report", "--out", str(out)]) == 2
    assert "the run directory holds a different matrix" in capsys.readouterr().err
    atomic_write_json(out / "spec.json", PRESETS["smoke"].to_dict())
    assert cli.main(["--preset", "smoke", "--report", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "In-distribution evaluation results" in text and not (out / "cells").exists()
    assert "**partial: 0 of" in (out / "index.md").read_text()
