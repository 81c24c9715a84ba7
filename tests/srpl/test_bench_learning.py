"""benchmarks/learning/bench_learning.py: agent names and ablation variants resolve to valid, distinct configs."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks" / "learning"))

import bench_learning as bl


def test_agents_and_variants_build_distinct_valid_configs(tmp_path):
    args = bl.main.__globals__["argparse"].Namespace(traffic="reactive", steps=1000, steps_per_epoch=500, workers=1,
                                                     cost_limit=1.0, torch_threads=1, hidden=[8],
                                                     rules="metadrive", task="paper")
    agents = [bl.parse_agent("ppo_lag"), bl.parse_agent("S-PPO_LAG")] + \
        [bl.parse_agent(f"s-ppo_lag:{v}") for v in bl.VARIANTS]
    configs = [bl.make_config(a, 3, {"synthetic": "womd-like"}, args) for a in agents]
    assert not configs[0].srpl and all(c.srpl for c in configs[1:])
    assert len({(c.srpl, c.s2c) for c in configs}) == len(configs)
    assert configs[2].s2c.p_input == "raw" and configs[1].s2c.p_input == "log"
    assert len({a.slug for a in agents}) == len(agents)
    for bad in ("sac", "ppo_lag:fifo", "s-ppo_lag:nope"):
        with pytest.raises(SystemExit):
            bl.parse_agent(bad)


def test_other_ego_split_holds_unseen_drives_of_the_training_maps(shared_scenarios):
    from srpl_sumo.scenario import find_scenario_files, load

    paths = [str(shared_scenarios / "womd_gpudrive"), str(shared_scenarios / "womd_scenarionet")]
    named = {s.scenario_id: s.ego_id for s in map(load, find_scenario_files(paths))}
    two = bl.other_ego_scenes(paths, 2)
    assert 0 < len(two) <= 2 * len(named)
    for s in two:
        base, _, ego = s.scenario_id.partition("@")
        assert base in named and ego == s.ego_id != named[base]  # another vehicle of a training scene
        assert s.track(s.ego_id).path_length_m() > 10.0
    four = bl.other_ego_scenes(paths, 4)
    assert len(four) > len(two) and {s.scenario_id for s in two} <= {s.scenario_id for s in four}


def test_s2c_calibration_averages_seeds_and_says_how_many_logged_auroc(tmp_path):
    import pandas as pd

    agent = bl.parse_agent("s-ppo_lag")
    run_dirs = {}
    for seed, auroc in ((0, None), (1, [0.8, 0.9])):  # seed 0 ran before the AUROC column existed
        run = tmp_path / f"seed{seed}"
        run.mkdir()
        cols = {"epoch": [1, 2], "env_steps": [100, 200], "s2c/target_accuracy": [0.5 + seed / 10, 0.6],
                "s2c/majority_accuracy": [0.55, 0.55]}
        if auroc is not None:
            cols.update({"s2c/target_auroc": auroc, "s2c/auroc": auroc, "s2c/target_skill": [0.1, -0.1],
                         "s2c/skill": [0.1, 0.2], "s2c/near_share": [0.2, 0.1]})
        pd.DataFrame(cols).to_csv(run / "progress.csv", index=False)
        run_dirs[(agent.slug, seed)] = run
    calib = bl.s2c_calibration([agent], [0, 1], run_dirs)
    assert calib["target_accuracy"].round(3).tolist() == [0.55, 0.6]  # the mean of both seeds
    assert calib["target_auroc"].tolist() == [0.8, 0.9] and calib["auroc_seeds"].tolist() == [1, 1]
    summary = bl.calibration_summary(calib)
    assert "1 seed logged these" in summary and "above 0.5 in 2/2 epochs" in summary
    assert "(above 0 in 1/2)" in summary
    assert "target accuracy above the majority bin in 1/2 epochs (median margin +0.025" in summary  # 0.55, 0.6 vs 0.55


def test_calibration_summary_counts_epochs_significant_for_every_seed(tmp_path):
    import pandas as pd

    agent = bl.parse_agent("s-ppo_lag:recent")
    run_dirs = {}
    for seed, p_values in ((0, [0.01, 0.20, 0.03]), (1, [0.04, 0.01, float("nan")])):
        run = tmp_path / f"seed{seed}"
        run.mkdir()
        pd.DataFrame({"epoch": [1, 2, 3], "env_steps": [100, 200, 300], "s2c/target_accuracy": [0.7, 0.7, 0.7],
                      "s2c/majority_accuracy": [0.55, 0.9, 0.6], "s2c/target_margin_p": p_values}
                     ).to_csv(run / "progress.csv", index=False)
        run_dirs[(agent.slug, seed)] = run
    calib = bl.s2c_calibration([agent], [0, 1], run_dirs)
    assert calib["target_significant"].tolist() == [1.0, 0.5, 1.0]  # epoch 3: only seed 0 logged it
    assert "p < 0.05 for every seed that logged it) in 2/3 epochs (majority bin, mean over seeds, at most 0.600 " \
           "there; 1 epoch(s) had a larger one)" in bl.calibration_summary(calib)
