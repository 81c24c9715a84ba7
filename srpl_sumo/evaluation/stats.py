"""Paired significance tests for baseline-vs-SRPL comparisons on the same scenarios.

The study reports a two-sided Wilcoxon signed-rank test per algorithm on Cost and SR with effect size
r = |z| / sqrt(n). Binary and zero-heavy metrics (SR, Cost) make ties and zero differences the rule, so
the method is pinned down exactly: zero differences dropped (Wilcoxon's "wilcox" method), average ranks
for ties with the tie-corrected variance, no continuity correction, normal approximation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm, rankdata

WILCOXON_METHOD = (
    "two-sided Wilcoxon signed-rank test on paired differences d = SRPL - baseline per scenario; "
    "zero differences dropped (zero_method='wilcox'), average ranks for ties with tie-corrected variance, "
    "no continuity correction, normal approximation (z); effect size r = |z| / sqrt(n) with n the number "
    "of pairs; Cohen: |r| < 0.1 negligible, < 0.3 small, < 0.5 medium, else large; no multiple-comparison "
    "correction. Equals scipy.stats.wilcoxon(zero_method='wilcox', correction=False, method='asymptotic')."
)


@dataclass(frozen=True)
class WilcoxonResult:
    """Outcome of `paired_wilcoxon`; z, p_value and r are NaN when every difference is zero."""

    n: int
    """Number of pairs (zeros included): the n of r = |z| / sqrt(n)."""
    n_nonzero: int
    """Pairs with a non-zero difference: the sample the ranks are taken over."""
    w_plus: float
    """Sum of ranks of positive differences d = x - y."""
    w_minus: float
    """Sum of ranks of negative differences."""
    z: float
    """Standardised W+ (signed: positive when x tends to exceed y)."""
    p_value: float
    """Two-sided p-value from the normal approximation."""
    r: float
    """Effect size |z| / sqrt(n)."""
    all_zero: bool
    """True when no pair differs, so no test is possible."""

    @property
    def significant(self) -> bool:
        """p < 0.05 (False when the test is undefined)."""
        return bool(self.p_value < 0.05) if not math.isnan(self.p_value) else False

    @property
    def cohen(self) -> str:
        return cohen_label(self.r)


def paired_wilcoxon(x: np.ndarray, y: np.ndarray) -> WilcoxonResult:
    """Wilcoxon signed-rank test of d = x - y (see the module docstring for the exact method)."""
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise ValueError(f"paired_wilcoxon: x and y differ in length ({x.size} vs {y.size})")
    if x.size == 0:
        raise ValueError("paired_wilcoxon: no pairs")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("paired_wilcoxon: x and y must be finite (NaN or inf found)")
    n = int(x.size)
    d = x - y
    d = d[d != 0.0]
    m = int(d.size)
    if m == 0:
        nan = float("nan")
        return WilcoxonResult(n=n, n_nonzero=0, w_plus=0.0, w_minus=0.0, z=nan, p_value=nan, r=nan, all_zero=True)
    ranks = rankdata(np.abs(d), method="average")
    w_plus = float(ranks[d > 0].sum())
    w_minus = float(ranks[d < 0].sum())
    _, tie_counts = np.unique(np.abs(d), return_counts=True)
    tie_term = float(np.sum(tie_counts.astype(np.float64) ** 3 - tie_counts)) / 48.0
    mean = m * (m + 1) / 4.0
    var = m * (m + 1) * (2 * m + 1) / 24.0 - tie_term
    z = (w_plus - mean) / math.sqrt(var)
    p = float(min(1.0, 2.0 * norm.sf(abs(z))))
    return WilcoxonResult(n=n, n_nonzero=m, w_plus=w_plus, w_minus=w_minus, z=float(z), p_value=p,
                          r=abs(z) / math.sqrt(n), all_zero=False)


def cohen_label(r: float) -> str:
    """Cohen's conventions for r: negligible < .1 <= small < .3 <= medium < .5 <= large ("n/a" for NaN)."""
    if r is None or math.isnan(r):
        return "n/a"
    a = abs(r)
    if a < 0.1:
        return "negligible"
    if a < 0.3:
        return "small"
    if a < 0.5:
        return "medium"
    return "large"
