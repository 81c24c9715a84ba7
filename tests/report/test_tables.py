"""Table I/II layouts, marks (best, bold improvements, significance), the Wilcoxon report, frame tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from srpl_sumo.evaluation.stats import paired_wilcoxon
from srpl_sumo.evaluation.summary import per_scenario_means, summarise_episodes
from srpl_sumo.report import TableBlock, results_frame, write_dataset_table, write_table_i, write_wilcoxon_report

ALGOS = ("cpo", "ppo_lag")


def _episodes(n, reward, cost_rate, success_rate, seed):
    rng = np.random.default_rng(seed)
    success = (rng.random(n) < success_rate).astype(int)
    return pd.DataFrame({"scenario_id": [f"s{i:03d}" for i in range(n)],
                         "reward": rng.normal(reward, 10, n), "cost": (rng.random(n) < cost_rate) * 2.0,
                         "route_completion": rng.uniform(0.3, 1.0, n), "success": success,
                         "out_of_road": 1 - success, "crash_steps": rng.integers(0, 3, n), "length": 100})


def _block():
    eps = {("cpo", False): _episodes(80, 50, 0.5, 0.5, 1), ("cpo", True): _episodes(80, 60, 0.1, 0.9, 2),
           ("ppo_lag", False): _episodes(80, 40, 0.3, 0.7, 3), ("ppo_lag", True): _episodes(80, 45, 0.32, 0.69, 4)}
    expert = _episodes(80, 100, 0.0, 1.0, 5)
    tests = {}
    for algo in ALGOS:
        for metric in ("Cost", "SR"):
            tests[(algo, metric)] = paired_wilcoxon(per_scenario_means(eps[(algo, True)], metric),
                                                    per_scenario_means(eps[(algo, False)], metric))
    return TableBlock("WOMD", summarise_episodes(expert), {k: summarise_episodes(v) for k, v in eps.items()}, tests)


def test_results_frame_marks():
    block = _block()
    frame = results_frame([block], ALGOS).set_index(["metric", "column"])
    assert list(dict.fromkeys(frame.index.get_level_values("column"))) == ["Expert", "CPO", "PPOLag", "S-CPO",
                                                                           "S-PPOLag"]
    # S-CPO is far better on cost and SR: bold, significant, best
    assert frame.loc[("Cost", "S-CPO"), "improved"] and frame.loc[("Cost", "S-CPO"), "significant"]
    assert frame.loc[("SR", "S-CPO"), "best"] and frame.loc[("Cost", "S-CPO"), "best"]
    # the Expert is never marked best, baselines are never bold
    assert not frame.loc[("Reward", "Expert"), "best"]
    assert not frame.loc[("Cost", "CPO"), "improved"]
    # Reward is not a tested metric: no bold there
    assert not frame.xs("Reward", level="metric")["improved"].any()
    assert frame.groupby(level="metric")["best"].sum().ge(1).all()


def test_a_tie_of_every_agent_marks_no_best():
    block = _block()
    same = {k: v.assign(mean=v["mean"].where(v.index != "SR", 0.0)) for k, v in block.agents.items()}
    frame = results_frame([TableBlock("X", block.expert, same, {})], ALGOS).set_index(["metric", "column"])
    assert not frame.xs("SR", level="metric")["best"].any()
    assert frame.xs("Reward", level="metric")["best"].sum() == 1


def test_table_files(tmp_path):
    block = _block()
    other = TableBlock("NuPlan", None, block.agents, block.wilcoxon)
    paths = write_table_i([block, other], ALGOS, tmp_path, n_scenarios=80)
    md = paths["md"].read_text()
    assert "| Environment | Metric | Expert | CPO | PPOLag | S-CPO | S-PPOLag |" in md
    assert "**" in md and "\\*" in md and "†" in md
    assert md.count("| Reward (↑) |") == 2 and "| – |" in md.replace(" – |", "| – |")  # no Expert for NuPlan
    tex = paths["tex"].read_text()
    assert r"\multicolumn{2}{c|}{\textbf{Non-SRPL}}" in tex and r"\cellcolor{blue!25}" in tex
    assert tex.count(r"\multirow{5}{*}") == 2 and r"\textbf{" in tex
    csv = pd.read_csv(paths["csv"])
    assert len(csv) == 2 * 5 * 5 and set(csv.columns) >= {"block", "metric", "column", "mean", "std", "best"}
    s_cpo_cost = csv[(csv.block == "WOMD") & (csv.metric == "Cost") & (csv.column == "S-CPO")].iloc[0]
    assert s_cpo_cost["mean"] == pytest.approx(block.agents[("cpo", True)].loc["Cost", "mean"], rel=1e-5)


def test_wilcoxon_report(tmp_path):
    block = _block()
    paths = write_wilcoxon_report({"Table I": [block]}, ALGOS, tmp_path)
    md = paths["md"].read_text()
    assert "zero_method='wilcox'" in md and "no continuity correction" in md
    csv = pd.read_csv(paths["csv"])
    assert len(csv) == 4 and set(csv["metric"]) == {"Cost", "SR"}
    row = csv[(csv.algo == "CPO") & (csv.metric == "SR")].iloc[0]
    assert row["z"] > 0 and row["significant"] and row["cohen"] in {"small", "medium", "large"}
    assert row["r"] == pytest.approx(abs(row["z"]) / np.sqrt(row["n"]), rel=1e-5)


def test_all_zero_test_in_report(tmp_path):
    same = _episodes(10, 1, 0.0, 1.0, 9)
    test = paired_wilcoxon(per_scenario_means(same, "SR"), per_scenario_means(same, "SR"))
    block = TableBlock("X", None, {("cpo", False): summarise_episodes(same), ("cpo", True): summarise_episodes(same)},
                       {("cpo", "SR"): test})
    md = write_wilcoxon_report({"T": [block]}, ["cpo"], tmp_path)["md"].read_text()
    assert "| NaN | NaN |" in md and "n/a" in md


def test_dataset_table(tmp_path):
    stats = pd.DataFrame({"vehicles": [85.18, 52.18], "track_length_m": [130.45, 90.42]},
                         index=pd.Index(["WOMD", "NuPlan"], name="dataset"))
    paths = write_dataset_table(stats, tmp_path)
    assert "| dataset | vehicles | track_length_m |" in paths["md"].read_text()
    assert "| WOMD | 85.18 | 130.45 |" in paths["md"].read_text()
    assert r"track\_length\_m" in paths["tex"].read_text()
    assert list(pd.read_csv(paths["csv"])["dataset"]) == ["WOMD", "NuPlan"]
