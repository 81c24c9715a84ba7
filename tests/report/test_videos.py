"""Report clips: Expert, best and worst agent (baseline and SRPL side by side), embedded in index.md."""

from __future__ import annotations

import numpy as np
import pandas as pd

from srpl_sumo.evaluation.video import read_video, write_video
from srpl_sumo.report.index import write_index
from srpl_sumo.report.videos import CLIP_PANEL_PX, LABEL_PX, write_report_clips


def _video(run_dir, name, rgb, n):
    frames = [np.full((96, 96, 3), rgb, np.uint8) for _ in range(n)]
    for i, f in enumerate(frames):  # a moving marker: GIF writers merge identical frames
        f[:8, i * 4:(i + 1) * 4] = 255
    path = write_video(frames, run_dir / "cells" / "c" / "videos" / name, fmt="gif")
    return str(path.relative_to(run_dir))


def _episodes(run_dir):
    rows = []
    colours = {("expert", False): (200, 200, 200), ("ppo_lag", False): (255, 0, 0), ("ppo_lag", True): (0, 255, 0),
               ("cpo", False): (0, 0, 255), ("cpo", True): (255, 255, 0)}
    reward = {("expert", False): 100.0, ("ppo_lag", False): 50.0, ("ppo_lag", True): 60.0, ("cpo", False): -10.0,
              ("cpo", True): 5.0}
    for (algo, srpl), rgb in colours.items():
        for k, scenario in enumerate(("sA", "sB", "sC")):
            crash = algo == "ppo_lag" and not srpl and scenario == "sB"  # the baseline crashes on sB only
            agent = "Expert" if algo == "expert" else ("S-" if srpl else "") + algo
            video = _video(run_dir, f"{algo}{srpl}_{scenario}", rgb, 10 + 10 * k) if k < 2 else ""
            rows.append({"agent": agent, "algo": algo, "srpl": srpl, "seed": -1 if algo == "expert" else 0,
                         "train_dataset": "" if algo == "expert" else "womd", "eval_dataset": "womd", "sigma": 0.0,
                         "scenario_id": scenario, "reward": reward[(algo, srpl)], "cost": 2.0 * crash,
                         "success": not crash, "out_of_road": False, "crash_steps": int(crash), "video": video})
    return pd.DataFrame(rows)


def test_clips_pick_expert_best_worst_and_the_failing_scenario(tmp_path):
    clips = write_report_clips(_episodes(tmp_path), tmp_path, tmp_path / "videos", {"womd": "WOMD"})
    names = [p.name for p in clips]
    assert names == ["womd_expert_sA.gif", "womd_best_ppo_lag_sB.gif", "womd_worst_cpo_sA.gif"]
    best = read_video(clips[1])
    assert best[0].shape == (CLIP_PANEL_PX + LABEL_PX, 2 * CLIP_PANEL_PX, 3)  # baseline | SRPL
    mid = LABEL_PX + CLIP_PANEL_PX // 2
    left, right = best[0][mid, CLIP_PANEL_PX // 2], best[0][mid, CLIP_PANEL_PX + CLIP_PANEL_PX // 2]
    assert left[0] > 200 and left[1] < 60 and right[1] > 200 and right[0] < 60  # red baseline, green SRPL
    assert len(best) == 10  # sB: 20 frames each, every 2nd
    index = write_index(tmp_path, title="t", config={}, versions={}, seeds=[0], scenario_set_hashes={},
                        sections={"Episode clips": clips})
    text = index.read_text()
    for p in clips:
        assert f"![{p.stem}](videos/{p.name})" in text


def test_no_videos_no_clips(tmp_path):
    df = _episodes(tmp_path).drop(columns="video")
    assert write_report_clips(df, tmp_path, tmp_path / "videos") == []
    df = _episodes(tmp_path)
    df["video"] = "cells/missing.mp4"  # unreadable videos are skipped, nothing raised
    assert write_report_clips(df, tmp_path, tmp_path / "videos") == []
