"""Rendering writes a real, non-blank picture."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np

from srpl_sumo.scenario.render import render_scenario
from srpl_sumo.scenario.synthetic import generate_scenario


def _assert_picture(path, min_red_px: int = 50):
    assert path.stat().st_size > 20_000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 500
    flat = img[..., :3].reshape(-1, 3)
    assert len(np.unique(np.round(flat * 255).astype(np.uint8), axis=0)) > 20  # not one colour
    red = (flat[:, 0] > 0.8) & (flat[:, 1] < 0.3) & (flat[:, 2] < 0.3)
    assert red.sum() > min_red_px  # the ego's path is drawn


def test_render_png(tmp_path):
    out = render_scenario(generate_scenario("womd-like", 0), tmp_path / "scene.png", dpi=100)
    assert out == tmp_path / "scene.png"
    _assert_picture(out)
    assert not list(tmp_path.glob(".*tmp"))  # written atomically, no temp file left


def test_render_pdf_writes_png_beside_it(tmp_path):
    out = render_scenario(generate_scenario("nuplan-like", 1), tmp_path / "scene.pdf", dpi=100)
    assert out.suffix == ".pdf" and out.read_bytes()[:4] == b"%PDF"
    _assert_picture(tmp_path / "scene.png")


def test_render_real_scenario(tmp_path, shared_scenarios):
    from srpl_sumo.scenario import load

    path = min((shared_scenarios / "nuscenes_scenarionet").glob("*.pkl"))
    _assert_picture(render_scenario(load(path), tmp_path / "real.png", dpi=100), min_red_px=10)
