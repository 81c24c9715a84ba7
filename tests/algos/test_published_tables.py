"""benchmarks/learning/published_tables.py: a run's tables from its policy files alone, each episode the one
`evaluate_policy` gives, and a rerun that resumes instead of driving again."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from srpl_sumo.algos.policy import save_policy
from srpl_sumo.env.config import task_config
from srpl_sumo.evaluation import evaluate_policy
from srpl_sumo.harness.scene_split import scene_split

from .test_policy_file import PAPER, _policy

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks" / "learning"))

import published_tables  # noqa: E402


def test_tables_from_policy_files_alone_resume_on_rerun(shared_scenarios, tmp_path, capsys):
    scenes = shared_scenarios / "womd_scenarionet"
    folder = tmp_path / "policies"
    for srpl in (False, True):
        save_policy(_policy(srpl, PAPER.obs_dim, PAPER.observation_layout),
                    folder / f"womd-ppo_lag-{'srpl' if srpl else 'base'}-s0.pt")
    out = tmp_path / "out"
    args = ["--policies", str(folder), "--train", f"womd={scenes}", "--zero-shot", "--val-fraction", "1",
            "--out", str(out)]
    assert published_tables.main(args) == 0
    printed = capsys.readouterr().out
    assert "scene split" in printed and "Wilcoxon" in printed
    table = pd.read_csv(out / "table_i_in_distribution.csv")
    assert len(table) and (out / "wilcoxon.csv").is_file() and (out / "table_i_vs_study.md").is_file()
    tests = pd.read_csv(out / "wilcoxon.csv")
    assert set(tests["metric"]) == {"SR", "Cost"} and set(tests["algo"]) == {"PPOLag"}

    # each agent's episodes are the ones the policy gives under the file's own env settings, scenes in split order
    got = pd.read_csv(out / "womd-ppo_lag-base-s0-on-womd.csv")
    val = [str(f) for f in scene_split(str(scenes), 1.0, 0).val]
    ref = evaluate_policy(_policy(False, PAPER.obs_dim, PAPER.observation_layout), val, traffic="replay",
                          config=task_config("paper", rules="metadrive"), progress=False)
    cols = ["scenario_id", "reward", "cost", "route_completion", "success", "length"]
    assert len(got) == len(val) == 2
    pd.testing.assert_frame_equal(got[cols], ref[cols], check_dtype=False)

    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*-on-womd.csv")}
    assert len(stamps) == 3  # the Expert and both policies
    assert published_tables.main(args) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*-on-womd.csv")} == stamps  # read back, not driven


def test_a_folder_without_policies_is_refused_in_one_line(tmp_path, capsys):
    assert published_tables.main(["--policies", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(tmp_path) in err and "--policies" in err


def test_each_files_training_set_is_checked_against_the_redrawn_split(shared_scenarios, tmp_path, capsys):
    """A file that records the split's training side is confirmed; one trained on another set is named, in one line
    on stderr, with the field; one exported before the field existed says so."""
    from srpl_sumo.utils.provenance import scenario_set_hash

    train = tuple(sorted(str(f) for f in (shared_scenarios / "womd_scenarionet").iterdir() if f.is_file()))
    files = {}
    for seed, recorded in enumerate((scenario_set_hash([Path(f) for f in train]),
                                     scenario_set_hash([Path(train[0])]), None)):
        policy = _policy(False, PAPER.obs_dim, PAPER.observation_layout)
        policy.train_scenario_set_hash = recorded
        files[("ppo_lag", False, seed)] = (save_policy(policy, tmp_path / f"womd-ppo_lag-base-s{seed}.pt"), policy)
    published_tables._check_training_set(files, train)
    out, err = capsys.readouterr()
    assert "womd-ppo_lag-base-s0.pt: trained on the split's training side" in out
    assert "womd-ppo_lag-base-s2.pt: train_scenario_set_hash: not recorded" in out
    assert err.count("\n") == 1 and "womd-ppo_lag-base-s1.pt: train_scenario_set_hash:" in err
