"""Plots come out as PNG and PDF from result files; the index links them and records provenance."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from srpl_sumo.evaluation.analysis import (
    action_stabilisation,
    add_lidar_noise,
    robustness_summary,
    stabilisation_comparison,
)
from srpl_sumo.report import (
    plot_action_scatter,
    plot_robustness,
    plot_training_curves,
    read_training_curve,
    write_index,
)


def _progress(path, seed, slope):
    steps = np.arange(1, 11) * 1000
    rng = np.random.default_rng(seed)
    pd.DataFrame({"charts/env_steps": steps, "charts/episode_return": slope * steps / 1000 + rng.normal(0, 1, 10),
                  "charts/episode_cost": 5 - steps / 4000, "losses/pi": 0.0}).to_csv(path, index=False)
    return path


def test_training_curves(tmp_path):
    curves = {(algo, srpl): [read_training_curve(_progress(tmp_path / f"{algo}{srpl}{s}.csv", s, 2 + srpl))
                             for s in range(3)] for algo in ("cpo", "p3o") for srpl in (False, True)}
    assert list(curves[("cpo", False)][0].columns) == ["step", "episode_return", "episode_cost"]
    paths = plot_training_curves(curves, tmp_path / "curves", title="t")
    assert [p.suffix for p in paths] == [".png", ".pdf"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[1].read_bytes()[:4] == b"%PDF"


def test_training_curve_names_missing_column(tmp_path):
    path = tmp_path / "progress.csv"
    pd.DataFrame({"charts/env_steps": [1], "charts/episode_return": [1.0]}).to_csv(path, index=False)
    with pytest.raises(ValueError, match="progress.csv: cost column"):
        read_training_curve(path)


class _Linear:
    """A deterministic 'policy': tanh of a fixed projection of the lidar part."""

    def __init__(self, gain):
        self.w = np.random.default_rng(0).normal(0, gain, (156, 2))

    def act(self, obs, deterministic=True):
        return np.tanh(obs @ self.w)


def test_robustness_and_stabilisation(tmp_path):
    rng = np.random.default_rng(1)
    frames = {s: pd.DataFrame({"scenario_id": list("abcd"), "reward": rng.normal(10 - 20 * s, 1, 4),
                               "cost": [0, 2 * (s > 0.05), 0, 0], "route_completion": 1.0, "success": 1,
                               "out_of_road": 0, "crash_steps": 0, "length": 10}) for s in (0.0, 0.1, 0.2)}
    rob = robustness_summary(frames)
    assert list(rob["sigma"]) == [0.0, 0.1, 0.2] and rob["cost_mean"].iloc[-1] == 0.5
    table = pd.concat([rob.assign(algo="cpo", srpl=s) for s in (False, True)])
    assert plot_robustness(table, tmp_path / "rob")[0].exists()

    obs = rng.random((100, 156)).astype(np.float32)
    noisy = add_lidar_noise(obs, 0.1, np.random.default_rng(0))
    assert np.array_equal(noisy[:, 120:], obs[:, 120:]) and not np.array_equal(noisy[:, :120], obs[:, :120])
    assert noisy.min() >= 0 and noisy.max() <= 1
    results = {("cpo", False): action_stabilisation(_Linear(1.0), obs, 0.1, repeats=4),
               ("cpo", True): action_stabilisation(_Linear(0.1), obs, 0.1, repeats=4)}
    comp = stabilisation_comparison(results)
    assert comp.loc[0, "srpl_var"] < comp.loc[0, "baseline_var"] and comp.loc[0, "srpl_reduction_pct"] > 50
    assert action_stabilisation(_Linear(1.0), obs, 0.0).total_var == 0.0
    actions = {k: {"clean": r.clean, "noisy": r.noisy} for k, r in results.items()}
    assert plot_action_scatter(actions, 0.1, tmp_path / "scatter")[1].exists()


def test_index_links_everything(tmp_path):
    (tmp_path / "tables").mkdir()
    table = tmp_path / "tables" / "t.md"
    table.write_text("# Title\n\n| a |\n|---|\n| 1 |\n")
    plot = tmp_path / "plots" / "p.png"
    plot.parent.mkdir()
    plot.write_bytes(b"x")
    index = write_index(tmp_path, title="run", config={"preset": "smoke"}, versions={"numpy": "2"}, seeds=[0, 1],
                        scenario_set_hashes={"womd/val": "abc"}, sections={"Tables": [table], "Plots": [plot]},
                        inline={"Table I": table}, notes=["wall time 1 s"])
    text = index.read_text()
    assert "[t.md](tables/t.md)" in text and "![p](plots/p.png)" in text
    assert "seeds: 0, 1" in text and "`abc`" in text and '"preset": "smoke"' in text and "| numpy | 2 |" in text
    assert "### Title" in text and "wall time 1 s" in text
