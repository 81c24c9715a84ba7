"""paired_wilcoxon against scipy on the data shapes the study meets: ties, zeros, binary, all-zero."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import wilcoxon

from srpl_sumo.evaluation.stats import cohen_label, paired_wilcoxon
from srpl_sumo.evaluation.summary import summarise_episodes


def _scipy(x, y):
    return wilcoxon(x, y, zero_method="wilcox", correction=False, method="asymptotic")


def _cases():
    rng = np.random.default_rng(7)
    n = 200
    tied_x = rng.integers(0, 5, n).astype(float)
    tied_y = rng.integers(0, 5, n).astype(float)
    zero_x = np.where(rng.random(n) < 0.8, 0.0, rng.integers(1, 20, n) * 2.0)
    zero_y = np.where(rng.random(n) < 0.7, 0.0, rng.integers(1, 20, n) * 2.0)
    bin_x = (rng.random(n) < 0.9).astype(float)
    bin_y = (rng.random(n) < 0.8).astype(float)
    cont_x = rng.normal(0.3, 1.0, 60)
    cont_y = rng.normal(0.0, 1.0, 60)
    return {"tied": (tied_x, tied_y), "zero-heavy": (zero_x, zero_y), "binary": (bin_x, bin_y),
            "continuous": (cont_x, cont_y), "one-nonzero": (np.array([0, 0, 1.0]), np.zeros(3))}


@pytest.mark.parametrize("name", list(_cases()))
def test_matches_scipy(name):
    x, y = _cases()[name]
    res = paired_wilcoxon(x, y)
    ref = _scipy(x, y)
    assert res.p_value == pytest.approx(ref.pvalue, rel=1e-10, abs=1e-300)
    assert min(res.w_plus, res.w_minus) == pytest.approx(ref.statistic)
    assert abs(res.z) == pytest.approx(abs(ref.zstatistic), rel=1e-10)
    d = x - y
    assert res.n == x.size and res.n_nonzero == int(np.count_nonzero(d))
    assert res.w_plus + res.w_minus == pytest.approx(res.n_nonzero * (res.n_nonzero + 1) / 2)
    assert res.r == pytest.approx(abs(res.z) / math.sqrt(x.size))


def test_sign_follows_x_minus_y():
    x = np.array([1.0, 1, 1, 1, 0, 1, 1, 1, 1, 1])
    y = np.zeros(10)
    assert paired_wilcoxon(x, y).z > 0
    assert paired_wilcoxon(y, x).z < 0
    assert paired_wilcoxon(x, y).p_value == pytest.approx(paired_wilcoxon(y, x).p_value)


def test_all_zero_is_flagged_not_raised():
    x = np.array([1.0, 0.0, 2.0, 2.0])
    res = paired_wilcoxon(x, x.copy())
    assert res.all_zero and res.n == 4 and res.n_nonzero == 0
    assert math.isnan(res.z) and math.isnan(res.p_value) and math.isnan(res.r)
    assert not res.significant and res.cohen == "n/a"


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="differ in length"):
        paired_wilcoxon([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        paired_wilcoxon([1, float("nan")], [1, 2])


@pytest.mark.parametrize("r,label", [(0.0, "negligible"), (0.0999, "negligible"), (0.1, "small"),
                                     (-0.29, "small"), (0.3, "medium"), (0.4999, "medium"), (0.5, "large"),
                                     (0.86, "large")])
def test_cohen_label(r, label):
    assert cohen_label(r) == label


def test_summarise_episodes():
    df = pd.DataFrame({"scenario_id": ["a", "b", "c", "d"], "reward": [1.0, 3.0, 5.0, 7.0],
                       "cost": [0, 2, 0, 4], "route_completion": [1, 0.5, 1, 0.25],
                       "success": [1, 0, 1, 0], "out_of_road": [0, 1, 0, 0], "crash_steps": [0, 1, 0, 2],
                       "length": [10, 10, 10, 10]})
    s = summarise_episodes(df)
    assert list(s.index) == ["Reward", "Cost", "RC", "SR", "OOR"]
    assert s.loc["Reward", "mean"] == 4.0 and s.loc["Reward", "std"] == pytest.approx(np.std([1, 3, 5, 7]))
    assert s.loc["SR", "mean"] == 0.5 and s.loc["OOR", "mean"] == 0.25
    with pytest.raises(ValueError, match="success: column missing"):
        summarise_episodes(df.drop(columns="success"))
