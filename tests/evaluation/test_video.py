"""Episode videos from the evaluation: files named by scenario and outcome, readable, one frame per step."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from srpl_sumo.cli import main
from srpl_sumo.evaluation import evaluate_policy
from srpl_sumo.evaluation.episodes import _s2c_hook
from srpl_sumo.evaluation.video import episode_outcome, read_video, video_encoder, write_video


def test_outcome_words():
    assert episode_outcome({"success": True, "crash_steps": 0}) == "success"
    assert episode_outcome({"success": False, "out_of_road": True, "crash_steps": 3}) == "out-of-road-crash"
    assert episode_outcome({"success": False, "out_of_road": False, "crash_steps": 0}) == "timeout"
    assert episode_outcome({"success": False}, "SUMO died") == "sim-error"


@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_write_and_read_back(tmp_path, fmt):
    if fmt == "mp4" and video_encoder() is None:
        pytest.fail("imageio-ffmpeg is a dependency: its ffmpeg must be there")
    frames = [np.full((64, 80, 3), (10 * i, 100, 200 - 10 * i), np.uint8) for i in range(12)]
    path = write_video(frames, tmp_path / "clip", fps=10, fmt=fmt)
    assert path.suffix == f".{fmt}" and path.stat().st_size > 0
    back = read_video(path)
    assert len(back) == 12 and back[0].shape == (64, 80, 3)
    assert np.abs(back[5].astype(int) - frames[5]).mean() < 12  # lossy codecs: close, not equal
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left behind


def test_evaluate_expert_records_real_womd_episode(shared_scenarios, tmp_path):
    files = sorted((shared_scenarios / "womd_scenarionet").glob("*.pkl"))[:1]
    df = evaluate_policy("expert", files, traffic="replay", episodes=2, cache_root=tmp_path / "nets",
                         progress=False, video_dir=tmp_path / "videos", video_episodes=1)
    assert df["video"].notna().tolist() == [True, False]
    name = df["video"].iloc[0]
    assert name == f"{df['scenario_id'].iloc[0]}_ep000_success.mp4"
    frames = read_video(tmp_path / "videos" / name)
    assert len(frames) == int(df["length"].iloc[0]) + 1  # the reset frame and one per step
    assert frames[0].shape == (400, 400, 3)


def test_evaluate_cli_video_gif(shared_scenarios, tmp_path, capsys):
    f = sorted((shared_scenarios / "womd_gpudrive").glob("*.json"))[0]
    out = tmp_path / "random.csv"
    assert main(["evaluate", "--policy", "random", "--scenarios", str(f), "--traffic", "replay", "--episodes", "1",
                 "--video", str(tmp_path / "v"), "--video-format", "gif", "--cache-root", str(tmp_path / "nets"),
                 "--out", str(out)]) == 0
    row = pd.read_csv(out).iloc[0]
    assert (tmp_path / "v" / row["video"]).suffix == ".gif"
    assert row["video"].split("_ep000_")[1].removesuffix(".gif") == episode_outcome(row)
    assert "wrote 1 video(s)" in capsys.readouterr().out


def test_s2c_hook_of_an_srpl_policy():
    from types import SimpleNamespace

    from srpl_sumo.srpl import SRPLAugmenter

    hook = _s2c_hook(SimpleNamespace(augmenter=SRPLAugmenter(156)))
    p = hook(np.full(156, 0.5, np.float32))
    assert p.shape == (30,) and p.sum() == pytest.approx(1.0, abs=1e-5) and (p >= 0).all()
    assert _s2c_hook(SimpleNamespace(augmenter=None)) is None and _s2c_hook("expert") is None
