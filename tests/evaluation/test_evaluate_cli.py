"""`srpl-sumo evaluate`: one CSV row per episode, a summary on stdout, one-line errors."""

from __future__ import annotations

import pandas as pd

from srpl_sumo.cli import main


def test_evaluate_expert_writes_one_row_per_episode(shared_scenarios, tmp_path, capsys):
    out = tmp_path / "expert.csv"
    scenarios = str(shared_scenarios / "womd_scenarionet")
    assert main(["evaluate", "--policy", "expert", "--scenarios", scenarios, "--traffic", "replay",
                 "--episodes", "3", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert len(df) == 3
    assert {"scenario_id", "reward", "cost", "route_completion", "success", "out_of_road", "crash_steps",
            "length"} <= set(df.columns)
    assert df.success.all()
    assert "SR" in capsys.readouterr().out


def test_evaluate_missing_checkpoint_is_one_line(shared_scenarios, tmp_path, capsys):
    code = main(["evaluate", "--policy", str(tmp_path / "nope.pt"), "--scenarios", str(shared_scenarios),
                 "--out", str(tmp_path / "x.csv")])
    assert code != 0
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nope.pt" in err
    assert not (tmp_path / "x.csv").exists()


def test_evaluate_with_metadrive_rules_records_them(shared_scenarios, tmp_path):
    import json

    out = tmp_path / "expert_md.csv"
    scenarios = str(shared_scenarios / "womd_scenarionet")
    assert main(["evaluate", "--policy", "expert", "--scenarios", scenarios, "--traffic", "replay",
                 "--rules", "metadrive", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert (df.rules == "metadrive").all() and (df.outcome == "success").all()
    assert not (df.success & df.out_of_road).any()
    assert json.loads(out.with_suffix(".csv.meta.json").read_text())["rules"] == "metadrive"
