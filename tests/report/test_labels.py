"""What the report calls things: generated sets are "synthetic ...-like", training-curve ticks read in k / M."""

from __future__ import annotations

import numpy as np
import pandas as pd

from srpl_sumo.harness.spec import DatasetSpec
from srpl_sumo.report import plots


def test_generated_sets_are_never_titled_as_the_real_data():
    assert DatasetSpec("womd").title == "synthetic WOMD-like"
    assert DatasetSpec("nuplan").title == "synthetic nuPlan-like"
    assert DatasetSpec("womd", source="../data/womd").title == "WOMD"  # the user's own files keep the name


def test_step_labels_are_short():
    assert [plots.step_label(x) for x in (0, 750, 75_000, 125_000, 1_250_000, 3_840_000)] == [
        "0", "750", "75k", "125k", "1.25M", "3.84M"]


def test_training_curve_ticks_use_the_short_labels(tmp_path, monkeypatch):
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, stem: figures.append(fig) or [])
    steps = np.arange(25_000, 150_001, 25_000)
    curve = pd.DataFrame({"step": steps, "episode_return": np.linspace(0, 1, len(steps)),
                          "episode_cost": np.linspace(1, 0, len(steps))})
    plots.plot_training_curves({("cpo", False): [curve], ("cpo", True): [curve]}, tmp_path / "t")
    (fig,) = figures
    for ax in fig.axes:
        fig.canvas.draw()
        labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
        assert labels and all(label.endswith(("k", "M")) or label == "0" for label in labels), labels
