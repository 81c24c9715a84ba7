"""Figures of the study, each saved as PNG and PDF: training curves, robustness curves, action scatter.

Plots read only result files (progress CSVs, robustness and stabilisation tables) so that a report can
be redrawn from a finished run without re-running anything.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import FuncFormatter
import numpy as np
import pandas as pd

from srpl_sumo.report.tables import ALGO_LABELS, agent_label
from srpl_sumo.utils.io import atomic_write

STEP_KEYS = ("charts/env_steps", "charts/global_step", "global_step", "env_steps", "total_env_steps", "step")
"""Progress-CSV columns tried, in order, for the x axis (environment steps)."""
RETURN_KEYS = ("charts/episode_return", "charts/ep_ret", "episode_return", "ep_ret")
"""Progress-CSV columns tried for the mean episode return."""
COST_KEYS = ("costs/episode_cost", "charts/episode_cost", "charts/ep_cost", "episode_cost", "ep_cost")
"""Progress-CSV columns tried for the mean episode cost."""

_COLOURS = {"cpo": "tab:blue", "ppo_lag": "tab:orange", "trpo_pid": "tab:green", "crpo": "tab:red",
            "p3o": "tab:purple"}


def _pick(columns: Sequence[str], keys: Sequence[str], path: Path, what: str) -> str:
    for key in keys:
        if key in columns:
            return key
    raise ValueError(f"{path}: {what}: none of the columns {', '.join(keys)} found")


def read_training_curve(progress_csv: Path) -> pd.DataFrame:
    """A trainer's progress CSV -> columns step, episode_return, episode_cost (rows without episodes dropped)."""
    progress_csv = Path(progress_csv)
    df = pd.read_csv(progress_csv)
    step = _pick(df.columns, STEP_KEYS, progress_csv, "step column")
    ret = _pick(df.columns, RETURN_KEYS, progress_csv, "return column")
    cost = _pick(df.columns, COST_KEYS, progress_csv, "cost column")
    out = pd.DataFrame({"step": pd.to_numeric(df[step], errors="coerce"),
                        "episode_return": pd.to_numeric(df[ret], errors="coerce"),
                        "episode_cost": pd.to_numeric(df[cost], errors="coerce")})
    return out.dropna().sort_values("step").reset_index(drop=True)


def save_figure(fig: plt.Figure, out_stem: Path) -> list[Path]:
    """Save as `<stem>.png` and `<stem>.pdf` atomically; closes the figure."""
    out_stem = Path(out_stem)
    paths = []
    for ext in ("png", "pdf"):
        path = out_stem.with_name(out_stem.name + f".{ext}")
        atomic_write(path, lambda p, ext=ext: fig.savefig(p, format=ext, dpi=120, bbox_inches="tight"))
        paths.append(path)
    plt.close(fig)
    return paths


def step_label(steps: float, _pos: object = None) -> str:
    """Environment steps as a short tick label: 750, 75k, 1.25M (long plain numbers run into each other)."""
    steps = float(steps)
    for scale, unit in ((1e6, "M"), (1e3, "k")):
        if abs(steps) >= scale:
            return f"{steps / scale:.3g}{unit}"
    return f"{steps:.0f}"


def _mean_spread(curves: Sequence[pd.DataFrame], column: str, grid: np.ndarray) -> tuple[np.ndarray, ...]:
    ys = np.stack([np.interp(grid, c["step"].to_numpy(float), c[column].to_numpy(float)) for c in curves])
    return ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def plot_training_curves(curves: Mapping[tuple[str, bool], Sequence[pd.DataFrame]], out_stem: Path,
                         title: str = "") -> list[Path]:
    """Return and cost vs steps per algorithm: baseline vs SRPL, mean over seeds with min-max band."""
    algos = [a for a in ALGO_LABELS if any((a, s) in curves for s in (False, True))]
    algos += sorted({a for a, _ in curves} - set(algos))
    fig, axes = plt.subplots(2, max(1, len(algos)), figsize=(3.2 * max(1, len(algos)), 5.2), squeeze=False)
    for j, algo in enumerate(algos):
        for srpl in (False, True):
            runs = [c for c in curves.get((algo, srpl), ()) if len(c)]
            if not runs:
                continue
            lo = max(c["step"].iloc[0] for c in runs)
            hi = min(c["step"].iloc[-1] for c in runs)
            grid = np.linspace(lo, hi, 100) if hi > lo else np.array([lo])
            style = {"color": "tab:green" if srpl else "tab:gray", "label": agent_label(algo, srpl)}
            for i, column in enumerate(("episode_return", "episode_cost")):
                mean, low, high = _mean_spread(runs, column, grid)
                ax = axes[i, j]
                ax.plot(grid, mean, marker="o" if grid.size == 1 else None, **style)
                if len(runs) > 1:
                    ax.fill_between(grid, low, high, color=style["color"], alpha=0.2, linewidth=0)
        axes[0, j].set_title(ALGO_LABELS.get(algo, algo))
        axes[1, j].set_xlabel("environment steps")
        for i in (0, 1):
            axes[i, j].xaxis.set_major_formatter(FuncFormatter(step_label))
        axes[0, j].legend(fontsize=7)
    axes[0, 0].set_ylabel("episode return")
    axes[1, 0].set_ylabel("episode cost")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, out_stem)


def plot_robustness(frame: pd.DataFrame, out_stem: Path, title: str = "") -> list[Path]:
    """Reward and cost vs lidar noise sigma; one colour per algorithm, dashed baseline, solid SRPL.

    `frame` columns: algo, srpl, sigma, reward_mean, cost_mean (e.g. `robustness_summary` rows).
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for (algo, srpl), group in frame.groupby(["algo", "srpl"], sort=True):
        group = group.sort_values("sigma")
        style = {"color": _COLOURS.get(algo, "black"), "linestyle": "-" if srpl else "--", "marker": "o",
                 "label": agent_label(algo, bool(srpl))}
        axes[0].plot(group["sigma"], group["reward_mean"], **style)
        axes[1].plot(group["sigma"], group["cost_mean"], **style)
    for ax, name in zip(axes, ("average reward", "average cost")):
        ax.set_xlabel("lidar noise σ")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, out_stem)


def plot_action_scatter(actions: Mapping[tuple[str, bool], Mapping[str, np.ndarray]], sigma: float,
                        out_stem: Path) -> list[Path]:
    """Mean action outputs, clean vs noisy, one row per algorithm: baseline (left) vs SRPL (right).

    `actions[(algo, srpl)]` holds 'clean' and 'noisy' arrays (N, 2) of [acceleration, steering].
    """
    algos = sorted({a for a, _ in actions}, key=lambda a: list(ALGO_LABELS).index(a) if a in ALGO_LABELS else 99)
    fig, axes = plt.subplots(max(1, len(algos)), 2, figsize=(8, 3.6 * max(1, len(algos))), squeeze=False)
    for i, algo in enumerate(algos):
        for j, srpl in enumerate((False, True)):
            ax = axes[i, j]
            data = actions.get((algo, srpl))
            ax.set_title(f"{agent_label(algo, srpl)}, σ = {sigma:g}")
            ax.set_xlim(-1.05, 1.05)
            ax.set_ylim(-1.05, 1.05)
            ax.set_xlabel("acceleration")
            ax.set_ylabel("steering")
            if data is None:
                continue
            ax.scatter(data["clean"][:, 0], data["clean"][:, 1], s=12, alpha=0.7, label="clean")
            ax.scatter(data["noisy"][:, 0], data["noisy"][:, 1], s=12, alpha=0.7, marker="x", label="noisy")
            ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out_stem)
