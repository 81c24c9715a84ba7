"""Short episode clips for the run's index.md: per dataset the Expert, and the best and the worst agent.

The evaluation cells record their first episodes as videos (`evaluate_policy(video_dir=...)`, the
`video` column of episodes.csv, relative to the run directory). Here, per evaluation dataset, the
agents are ranked by mean reward; for the best and for the worst one, its baseline and SRPL variants
are shown side by side on one recorded scenario, chosen where one of them crashes or leaves the road
(else the first both recorded). Clips are GIFs, which every Markdown viewer shows inline.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
from PIL import Image, ImageDraw, ImageFont

from srpl_sumo.evaluation.video import episode_outcome, read_video, safe_name, write_video

CLIP_PANEL_PX = 240
"""Side of one panel in a clip."""
CLIP_MAX_FRAMES = 60
"""Frames per clip after taking every `CLIP_STRIDE`-th: 12 s of driving at the env's 10 steps/s."""
CLIP_STRIDE = 2
LABEL_PX = 16


def _panel(frame: np.ndarray, label: str) -> np.ndarray:
    img = Image.fromarray(frame).resize((CLIP_PANEL_PX, CLIP_PANEL_PX), Image.BILINEAR)
    out = Image.new("RGB", (CLIP_PANEL_PX, CLIP_PANEL_PX + LABEL_PX), (14, 15, 17))
    out.paste(img, (0, LABEL_PX))
    ImageDraw.Draw(out).text((3, 2), label, fill=(235, 235, 235), font=ImageFont.load_default())
    return np.asarray(out)


def compose_clip(videos: list[tuple[str | os.PathLike, str]], stem: str | os.PathLike, fps: float = 10.0) -> Path:
    """One GIF of the videos side by side (each labelled), in step; a shorter episode holds its last frame."""
    clips = [read_video(path)[::CLIP_STRIDE][:CLIP_MAX_FRAMES] for path, _ in videos]
    clips = [c for c in clips if c]
    if not clips:
        raise ValueError(f"{stem}: videos: no frame to compose")
    n = max(len(c) for c in clips)
    frames = [np.concatenate([_panel(c[min(i, len(c) - 1)], label) for c, (_, label) in zip(clips, videos)], axis=1)
              for i in range(n)]
    return write_video(frames, stem, fps=fps / CLIP_STRIDE, fmt="gif")


def _recorded(df: pd.DataFrame) -> pd.DataFrame:
    if "video" not in df:
        return df.iloc[:0]
    return df[df["video"].fillna("").astype(str).str.len() > 0]


def _label(row: Mapping[str, Any]) -> str:
    return f"{row['agent']}: {episode_outcome(row)}"


def _pair_clip(df: pd.DataFrame, algo: str, run_dir: Path, out_dir: Path, tag: str, dataset: str) -> Path | None:
    """Baseline and SRPL of `algo` side by side on one recorded scenario (one where either fails, if any)."""
    rec = _recorded(df[df["algo"] == algo])
    variants = [rec[rec["srpl"].astype(bool) == v] for v in (False, True)]
    variants = [v for v in variants if len(v)]
    if not variants:
        return None
    seeds = set(variants[0]["seed"])
    for v in variants[1:]:
        seeds &= set(v["seed"])
    if not seeds:
        variants = variants[:1]
        seeds = set(variants[0]["seed"])
    seed = min(seeds)
    variants = [v[v["seed"] == seed].drop_duplicates("scenario_id").set_index("scenario_id") for v in variants]
    common = sorted(set.intersection(*(set(v.index) for v in variants)))
    if not common:
        return None
    failing = [s for s in common if any(bool(v.loc[s, "out_of_road"]) or int(v.loc[s, "crash_steps"]) > 0
                                        for v in variants)]
    scenario = (failing or common)[0]
    rows = [v.loc[scenario] for v in variants]
    videos = [(run_dir / str(r["video"]), _label(r)) for r in rows]
    stem = out_dir / f"{safe_name(dataset)}_{tag}_{safe_name(algo)}_{safe_name(scenario)}"
    return compose_clip(videos, stem)


def write_report_clips(episodes: pd.DataFrame, run_dir: str | os.PathLike, out_dir: str | os.PathLike,
                       titles: Mapping[str, str] | None = None) -> list[Path]:
    """Per evaluation dataset: the Expert's clip, then the best and the worst agent's (by mean reward).

    `episodes`: the report's per-episode table (agent, algo, srpl, seed, train_dataset, eval_dataset,
    sigma, and `video` paths relative to `run_dir`). Datasets without recorded videos are left out;
    a video that cannot be read is skipped with the rest written.
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    written: list[Path] = []
    if "video" not in episodes or episodes.empty:
        return written
    df = episodes[episodes["sigma"].astype(float) == 0.0]
    for dataset in dict.fromkeys(df["eval_dataset"].astype(str)):
        here = df[df["eval_dataset"].astype(str) == dataset]
        title = (titles or {}).get(dataset, dataset)
        expert = _recorded(here[here["agent"] == "Expert"])
        if len(expert):
            row = expert.iloc[0]
            _keep(written, compose_clip, [(run_dir / str(row["video"]), f"Expert ({title}): {episode_outcome(row)}")],
                  out_dir / f"{safe_name(dataset)}_expert_{safe_name(row['scenario_id'])}")
        agents = here[(here["agent"] != "Expert") & (here["train_dataset"].astype(str) == dataset)]
        if len(agents):  # agents = algorithm x variant; the clip shows the picked agent's algorithm, both variants
            means = agents.groupby(["algo", "srpl"])["reward"].mean().sort_values()
            best, worst = means.index[-1][0], means.index[0][0]
            picks = [("best", best), ("worst", worst)] if worst != best else [("best-and-worst", best)]
            for tag, algo in picks:
                _keep(written, _pair_clip, agents, algo, run_dir, out_dir, tag, dataset)
    return written


def _keep(written: list[Path], make, *args: Any) -> None:
    """Append the clip `make(*args)` writes; a missing or unreadable video only drops that clip."""
    try:
        path = make(*args)
    except (OSError, ValueError, RuntimeError, KeyError):
        return
    if path is not None:
        written.append(path)
