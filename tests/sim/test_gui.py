"""sumo-gui through TraCI (under Xvfb): the watch command, its screenshot, and the same episode as libsumo's."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from srpl_sumo.cli import main
from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv
from srpl_sumo.env.render import CAT_PARKED, CAT_REACTIVE, COLOURS
from srpl_sumo.sim.gui import GuiSession
from xvfb_display import xvfb_display


@pytest.fixture(scope="module")
def display():
    with xvfb_display() as d:
        yield d


@pytest.fixture(scope="module")
def womd_file(shared_scenarios):
    return sorted((shared_scenarios / "womd_scenarionet").glob("*.pkl"))[0]


@pytest.mark.slow
def test_watch_under_xvfb_takes_a_non_empty_screenshot(display, womd_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DISPLAY", display)
    shot = tmp_path / "gui.png"
    code = main(["watch", "--policy", "expert", "--scenario", str(womd_file), "--steps", "25", "--delay", "0",
                 "--screenshot", str(shot), "--quit", "--cache-root", str(tmp_path / "nets")])
    assert code == 0
    out = capsys.readouterr().out
    assert "length=25" in out and f"wrote {shot}" in out
    img = np.asarray(Image.open(shot).convert("RGB"))
    assert img.shape[0] >= 400 and img.shape[1] >= 400
    colours, counts = np.unique(img.reshape(-1, 3), axis=0, return_counts=True)
    assert len(colours) >= 8 and counts.max() < 0.9 * counts.sum()  # ground, roads, markings, cars: not blank
    # the cars SUMO drives are coloured as in the frames; the parked ones it does not drive are polygons
    assert (img == COLOURS[CAT_REACTIVE]).all(axis=2).sum() > 50
    assert (img == COLOURS[CAT_PARKED]).all(axis=2).sum() > 50


def test_watch_without_display_is_one_line(womd_file, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["watch", "--policy", "expert", "--scenario", str(womd_file)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no display" in err and "--video" in err


@pytest.mark.slow
def test_gui_session_runs_the_same_episode_as_libsumo(display, womd_file, tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", display)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, 2))
    runs = []
    for gui in (False, True):
        env = ScenarioDrivingEnv(scenarios=[womd_file], traffic="reactive", cache_root=tmp_path / "nets",
                                 config=DrivingConfig())
        if gui:
            env.session = GuiSession(env.config.sumo, delay_ms=0, quit_on_end=True)
        env.reset(seed=4)
        run = []
        for a in actions:
            obs, reward, term, trunc, info = env.step(a)
            run.append((obs, reward, env.traffic.frame(env.prep.first_step + env.ep.t).corners))
            if term or trunc:
                break
        assert env.traffic.num_active > 0  # SUMO drives vehicles in this scene
        env.close()
        runs.append(run)
    assert len(runs[0]) == len(runs[1])
    for (o1, r1, c1), (o2, r2, c2) in zip(*runs):
        np.testing.assert_allclose(o1, o2, atol=1e-5)
        assert r1 == pytest.approx(r2, abs=1e-6)
        np.testing.assert_allclose(c1, c2, atol=1e-3)  # TraCI sends positions as doubles too
